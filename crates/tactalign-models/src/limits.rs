//! Bounds on what a config may ask for, checked before anything is allocated: a
//! width, layer count or step count far past any real model is refused with the
//! field's name instead of aborting on a failed allocation.

use crate::error::{ModelError, Result};

/// The widest layer, latent or observation any model may have.
pub const MAX_WIDTH: usize = 16_384;
/// The most layers of one kind.
pub const MAX_LAYERS: usize = 256;
/// The most parameters a model may have (4 bytes each, and twice that again for
/// AdamW's moments): 2 GB of weights.
pub const MAX_PARAMETERS: f64 = 5e8;
/// The most optimizer steps of one run.
pub const MAX_STEPS: usize = 100_000_000;
/// The largest batch.
pub const MAX_BATCH: usize = 65_536;

/// Refuses any `(name, value, max)` outside `1..=max`, naming `prefix.name`.
pub fn counts(prefix: &str, fields: &[(&str, usize, usize)]) -> Result<()> {
    for &(name, value, max) in fields {
        if value == 0 {
            return Err(ModelError::config(format!("{prefix}.{name}"), value, "must be at least 1"));
        }
        if value > max {
            return Err(ModelError::config(format!("{prefix}.{name}"), value, format!("must be at most {max}")));
        }
    }
    Ok(())
}

/// Refuses a model of about `estimate` parameters beyond [`MAX_PARAMETERS`],
/// naming `prefix` (the config whose sizes it comes from).
pub fn parameters(prefix: &str, estimate: f64) -> Result<()> {
    if estimate > MAX_PARAMETERS {
        return Err(ModelError::config(
            prefix,
            format!("about {estimate:.2e} parameters"),
            format!("a model may have at most {MAX_PARAMETERS:.0e}; lower its widths or layer counts"),
        ));
    }
    Ok(())
}

/// Parameters of `layers` pre-norm transformer layers of width `d` and
/// feed-forward width `ff_mult * d` (attention 4 d^2, feed-forward 2 ff_mult d^2).
pub fn transformer_parameters(layers: usize, d: usize, ff_mult: usize) -> f64 {
    let d = d as f64;
    layers as f64 * d * d * (4.0 + 2.0 * ff_mult as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_refused_outside_their_range_by_name() {
        assert!(counts("m", &[("a", 1, 4), ("b", 4, 4)]).is_ok());
        let err = counts("m", &[("a", 1, 4), ("b", 5, 4)]).unwrap_err().to_string();
        assert!(err.contains("m.b = 5") && err.contains("at most 4"), "{err}");
        assert!(counts("m", &[("a", 0, 4)]).unwrap_err().to_string().contains("m.a = 0"));
        assert!(parameters("m", 1e12).unwrap_err().to_string().contains("invalid config: m"));
    }

    /// Training fields that allocate nothing whatever their size (a seed, periods).
    const HARMLESS: [&str; 6] = ["seed", "warmup_steps", "log_every", "valid_every", "save_every", "valid_batches"];

    /// Every integer field of `config` (and of its `train`) set to 10^12 in turn:
    /// `validate` must refuse it, naming a field, before any model is built.
    fn every_count_past_its_bound_is_refused<C>(config: &C, validate: impl Fn(&C) -> Result<()>)
    where
        C: serde::Serialize + serde::de::DeserializeOwned,
    {
        let json = serde_json::to_value(config).unwrap();
        let mut fields = Vec::new();
        for (name, value) in json.as_object().unwrap() {
            match value {
                serde_json::Value::Number(n) if n.is_u64() => fields.push(vec![name.clone()]),
                serde_json::Value::Object(inner) => {
                    for (inner_name, v) in inner {
                        if v.as_u64().is_some() && !HARMLESS.contains(&inner_name.as_str()) {
                            fields.push(vec![name.clone(), inner_name.clone()]);
                        }
                    }
                }
                _ => {}
            }
        }
        assert!(fields.len() >= 5, "{fields:?}");
        for field in fields {
            let mut edited = json.clone();
            let slot = field.iter().fold(&mut edited, |v, key| &mut v[key.as_str()]);
            *slot = 1_000_000_000_000u64.into();
            let config: C = serde_json::from_value(edited).unwrap();
            let err = validate(&config).expect_err(&format!("{field:?} = 10^12 was accepted")).to_string();
            assert!(err.starts_with("invalid config: "), "{field:?}: {err}");
        }
    }

    #[test]
    fn no_config_field_past_its_bound_gets_through() {
        use crate::align::flow::FlowConfig;
        use crate::encoder::EncoderConfig;
        use crate::policy::PolicyConfig;
        use tactalign_data::Preset;
        every_count_past_its_bound_is_refused(&EncoderConfig::preset(Preset::Default), EncoderConfig::validate);
        every_count_past_its_bound_is_refused(&PolicyConfig::preset(Preset::Default), PolicyConfig::validate);
        every_count_past_its_bound_is_refused(&FlowConfig::preset(Preset::Default), FlowConfig::validate);
    }
}
