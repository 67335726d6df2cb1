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
}
