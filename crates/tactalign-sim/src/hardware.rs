//! Sensor and physics variants of the benchmark: the same tasks, objects and
//! demonstrators recorded with another glove, another skin or other fingertips, so a
//! method is measured on more than the sensor pair it was developed on.
//!
//! | hardware | what differs from `standard` |
//! |---|---|
//! | `standard` | nothing: the OSMO-like glove, the 30-taxel Xela-like skin, the default fingertips |
//! | `glove_response` | the glove saturates sooner and harder on normal force, reads shear more strongly, with 2.5 x the crosstalk and 1.8 x the noise |
//! | `skin_4x4` | the skin has 16 taxels in a 4 x 4 grid on the pad (no taxels on the tip), 2 x the noise and 1.25 x the drift |
//! | `firm_tips` | both hands' fingertips are stiffer (robot 3 x, human 1.6 x; damping by the square root, so the damping ratio stays) and more slippery (friction 0.8 -> 0.5 robot, 1.0 -> 0.7 human) |
//!
//! A variant is a [`crate::synth::SynthConfig`] field (`synth --hardware`), recorded in
//! the manifest; everything it draws (crosstalk, rest levels, sessions) comes from the
//! benchmark's seed. Closed-loop rollouts use the standard hardware.

use serde::{Deserialize, Serialize};
use tactalign_data::recording::{Embodiment, Finger, SKIN_TIP, SensorLayout};

use crate::hand::Hand;
use crate::sensors::glove::GloveParams;
use crate::sensors::skin::SkinParams;

/// Which hardware the benchmark is recorded with (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HardwareVariant {
    /// The benchmark's own glove, skin and fingertips.
    #[default]
    Standard,
    /// A glove with another response curve, gain and crosstalk.
    GloveResponse,
    /// A skin with 16 taxels in a 4 x 4 grid, noisier.
    #[serde(rename = "skin_4x4")]
    Skin4x4,
    /// Stiffer, more slippery fingertips on both hands.
    FirmTips,
}

impl HardwareVariant {
    /// Every variant, `standard` first.
    pub const ALL: [HardwareVariant; 4] = [
        HardwareVariant::Standard,
        HardwareVariant::GloveResponse,
        HardwareVariant::Skin4x4,
        HardwareVariant::FirmTips,
    ];

    /// The name on the command line and in the manifest.
    pub fn name(self) -> &'static str {
        match self {
            HardwareVariant::Standard => "standard",
            HardwareVariant::GloveResponse => "glove_response",
            HardwareVariant::Skin4x4 => "skin_4x4",
            HardwareVariant::FirmTips => "firm_tips",
        }
    }

    /// Whether this is the standard benchmark.
    pub fn is_standard(&self) -> bool {
        *self == HardwareVariant::Standard
    }

    /// The glove's layout and model parameters.
    pub fn glove(self) -> (SensorLayout, GloveParams) {
        let standard = GloveParams::default();
        let params = match self {
            HardwareVariant::GloveResponse => GloveParams {
                normal_amplitude: 7000.0,
                normal_saturation_n: 2.0,
                shear_amplitude: 6500.0,
                shear_saturation_n: 2.0,
                crosstalk: 0.3,
                noise: 80.0,
                ..standard
            },
            _ => standard,
        };
        (SensorLayout::glove(), params)
    }

    /// The skin's layout and model parameters.
    pub fn skin(self) -> (SensorLayout, SkinParams) {
        match self {
            HardwareVariant::Skin4x4 => {
                let params = SkinParams { noise: 2.0, drift: 1.5, ..SkinParams::default() };
                (skin_grid(4, 4), params)
            }
            _ => (SensorLayout::skin(), SkinParams::default()),
        }
    }

    /// The hand of `embodiment`.
    pub fn hand(self, embodiment: Embodiment) -> Hand {
        let mut hand = Hand::of(embodiment);
        if self == HardwareVariant::FirmTips {
            let (stiffness, friction) = match embodiment {
                Embodiment::Human => (1.6, 0.7),
                Embodiment::Robot => (3.0, 0.5),
            };
            hand.tip.stiffness_n_per_m *= stiffness;
            hand.tip.damping_n_s_per_m *= stiffness.sqrt();
            hand.tip.friction = friction;
        }
        hand
    }
}

impl std::fmt::Display for HardwareVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for HardwareVariant {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        HardwareVariant::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| {
            let names: Vec<&str> = HardwareVariant::ALL.iter().map(|v| v.name()).collect();
            format!("unknown hardware {s:?}, expected one of {}", names.join(", "))
        })
    }
}

/// A skin of `rows x columns` taxels on the straight section of a [`SKIN_TIP`]
/// fingertip's pad: rows 5 mm apart along the finger, columns 0.45 rad apart around
/// it, centred on the pad; the standard skin's units, threshold and clamp.
pub fn skin_grid(rows: usize, columns: usize) -> SensorLayout {
    const ROW_PITCH_M: f32 = 0.005;
    const COLUMN_PITCH_RAD: f32 = 0.45;
    let r = SKIN_TIP.radius_m;
    let centred = |i: usize, n: usize| i as f32 - (n.max(1) - 1) as f32 / 2.0;
    let mut taxels = Vec::with_capacity(rows * columns);
    for row in 0..rows {
        for column in 0..columns {
            let theta = COLUMN_PITCH_RAD * centred(column, columns);
            taxels.push([ROW_PITCH_M * centred(row, rows), r * theta.sin(), r * theta.cos()]);
        }
    }
    SensorLayout {
        model: format!("xela-like skin, {rows} x {columns} grid"),
        fingers: Finger::ALL.to_vec(),
        taxel_pos_in_fingertip_m: taxels,
        ..SensorLayout::skin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_match_the_serde_names() {
        for v in HardwareVariant::ALL {
            assert_eq!(v.name().parse::<HardwareVariant>(), Ok(v));
            assert_eq!(serde_json::to_string(&v).unwrap(), format!("\"{}\"", v.name()));
        }
        assert!("soft".parse::<HardwareVariant>().unwrap_err().contains("standard, glove_response"));
    }

    #[test]
    fn the_standard_variant_is_the_benchmark_hardware() {
        let v = HardwareVariant::Standard;
        assert_eq!(v.glove(), (SensorLayout::glove(), GloveParams::default()));
        assert_eq!(v.skin(), (SensorLayout::skin(), SkinParams::default()));
        for e in Embodiment::ALL {
            assert_eq!(v.hand(e), Hand::of(e));
        }
    }

    #[test]
    fn the_grid_skin_lies_on_the_pad_of_the_fingertip() {
        let layout = skin_grid(4, 4);
        assert_eq!(layout.taxels_per_finger(), 16);
        let h = SKIN_TIP.half_length_m;
        for [x, y, z] in layout.taxel_pos_in_fingertip_m {
            assert!(x.abs() <= h, "{x}");
            assert!(((y * y + z * z).sqrt() - SKIN_TIP.radius_m).abs() < 1e-6);
            assert!(z > 0.0, "taxels face the pad: {z}");
        }
    }

    #[test]
    fn firm_tips_are_stiffer_and_more_slippery() {
        for e in Embodiment::ALL {
            let (standard, firm) = (Hand::of(e).tip, HardwareVariant::FirmTips.hand(e).tip);
            assert!(firm.stiffness_n_per_m > standard.stiffness_n_per_m);
            assert!(firm.friction < standard.friction);
        }
    }
}
