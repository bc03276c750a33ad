//! [`State`]: the error states of the odometer-aided INS, named once. The
//! filter's state layout, the names in reports and histories, and the
//! observability analysis's columns are all derived from this list.

use serde::{Deserialize, Serialize};

/// One scalar error state of the odometer-aided INS (the paper's eq. 8 state
/// with the odometer parameters of eq. 34), in the order of [`State::ALL`]:
/// attitude error `φ` (n-frame, rad), velocity error `δv^n` (m/s), gyro bias
/// `ε^b` (rad/s), accelerometer bias `∇^b` (m/s²), lever arm `l^b` (m), scale
/// factor `k`, mounting angles `αx, αy, αz` (rad).
///
/// The serialised name ([`State::name`]) is the one reports, histories and
/// verdicts use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum State {
    /// Attitude error about East (rad).
    #[serde(rename = "phi_e")]
    PhiE,
    /// Attitude error about North (rad).
    #[serde(rename = "phi_n")]
    PhiN,
    /// Attitude error about Up, the heading error (rad).
    #[serde(rename = "phi_u")]
    PhiU,
    /// East velocity error (m/s).
    #[serde(rename = "v_e")]
    VelE,
    /// North velocity error (m/s).
    #[serde(rename = "v_n")]
    VelN,
    /// Up velocity error (m/s).
    #[serde(rename = "v_u")]
    VelU,
    /// Gyro bias, body x (rad/s).
    #[serde(rename = "b_gx")]
    GyroBiasX,
    /// Gyro bias, body y (rad/s).
    #[serde(rename = "b_gy")]
    GyroBiasY,
    /// Gyro bias, body z (rad/s).
    #[serde(rename = "b_gz")]
    GyroBiasZ,
    /// Accelerometer bias, body x (m/s²).
    #[serde(rename = "b_ax")]
    AccelBiasX,
    /// Accelerometer bias, body y (m/s²).
    #[serde(rename = "b_ay")]
    AccelBiasY,
    /// Accelerometer bias, body z (m/s²).
    #[serde(rename = "b_az")]
    AccelBiasZ,
    /// Lever arm, body x (m).
    #[serde(rename = "l_x")]
    LeverX,
    /// Lever arm, body y (m).
    #[serde(rename = "l_y")]
    LeverY,
    /// Lever arm, body z (m).
    #[serde(rename = "l_z")]
    LeverZ,
    /// Odometer scale factor `k` of `y = v/k` (eq. 4), dimensionless.
    #[serde(rename = "k")]
    ScaleK,
    /// Mounting angle `αx` (rad, eq. 3).
    #[serde(rename = "alpha_x")]
    AlphaX,
    /// Mounting angle `αy` (rad, eq. 3): never observable from the odometer.
    #[serde(rename = "alpha_y")]
    AlphaY,
    /// Mounting angle `αz` (rad, eq. 3).
    #[serde(rename = "alpha_z")]
    AlphaZ,
}

impl State {
    /// Every state, in the canonical order.
    pub const ALL: [State; 19] = [
        State::PhiE,
        State::PhiN,
        State::PhiU,
        State::VelE,
        State::VelN,
        State::VelU,
        State::GyroBiasX,
        State::GyroBiasY,
        State::GyroBiasZ,
        State::AccelBiasX,
        State::AccelBiasY,
        State::AccelBiasZ,
        State::LeverX,
        State::LeverY,
        State::LeverZ,
        State::ScaleK,
        State::AlphaX,
        State::AlphaY,
        State::AlphaZ,
    ];
    /// The attitude errors, East, North, Up.
    pub const ATTITUDE: [State; 3] = [State::PhiE, State::PhiN, State::PhiU];
    /// The velocity errors, East, North, Up.
    pub const VELOCITY: [State; 3] = [State::VelE, State::VelN, State::VelU];
    /// The gyro biases, body x, y, z.
    pub const GYRO_BIAS: [State; 3] = [State::GyroBiasX, State::GyroBiasY, State::GyroBiasZ];
    /// The accelerometer biases, body x, y, z.
    pub const ACCEL_BIAS: [State; 3] = [State::AccelBiasX, State::AccelBiasY, State::AccelBiasZ];
    /// The lever-arm components, body x, y, z.
    pub const LEVER_ARM: [State; 3] = [State::LeverX, State::LeverY, State::LeverZ];

    /// Position in [`State::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The short name used in reports, histories and verdicts (`"b_gx"`, `"alpha_z"`).
    pub const fn name(self) -> &'static str {
        match self {
            State::PhiE => "phi_e",
            State::PhiN => "phi_n",
            State::PhiU => "phi_u",
            State::VelE => "v_e",
            State::VelN => "v_n",
            State::VelU => "v_u",
            State::GyroBiasX => "b_gx",
            State::GyroBiasY => "b_gy",
            State::GyroBiasZ => "b_gz",
            State::AccelBiasX => "b_ax",
            State::AccelBiasY => "b_ay",
            State::AccelBiasZ => "b_az",
            State::LeverX => "l_x",
            State::LeverY => "l_y",
            State::LeverZ => "l_z",
            State::ScaleK => "k",
            State::AlphaX => "alpha_x",
            State::AlphaY => "alpha_y",
            State::AlphaZ => "alpha_z",
        }
    }

    /// The state of a short name, if it is one.
    pub fn from_name(name: &str) -> Option<State> {
        State::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl core::fmt::Display for State {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_names_and_serde_agree() {
        for (i, s) in State::ALL.into_iter().enumerate() {
            assert_eq!(s.index(), i);
            assert_eq!(State::from_name(s.name()), Some(s));
            let json = serde_json::to_string(&s).expect("a unit variant serialises");
            assert_eq!(json, format!("\"{}\"", s.name()));
            let back: State = serde_json::from_str(&json).expect("and reads back");
            assert_eq!(back, s);
        }
        assert_eq!(State::from_name("bg_x"), None);
    }
}
