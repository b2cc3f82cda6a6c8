//! Quadrotor parameters (the sidecar `assets/robots/quadrotor.json`), kinematic motion primitives
//! (level / climb / descend × left / straight / right) and their thrust feasibility.
//!
//! A primitive flies for `duration` seconds at horizontal speed `speed` along a circular arc of radius
//! `turn_radius` (or straight), while climbing or descending at `climb_rate`. It is integrated exactly
//! (a helix segment). Feasibility is the steady-state force balance: the rotors must supply
//! `F = m·(a_c + g·ẑ) + c_d·v`, with `a_c = speed²/turn_radius` the centripetal acceleration and `c_d` a
//! linear drag coefficient; the primitive is feasible when `|F|` stays within the usable thrust
//! `(1 − reserve)·T_max` and the tilt of `F` from vertical within `max_tilt`.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{Result, RobotError};

/// Physical parameters of a quadrotor (SI units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuadrotorParams {
    /// URDF file of the same vehicle (relative to the sidecar).
    pub urdf: String,
    /// Total mass (kg).
    pub mass_kg: f64,
    /// Principal moments of inertia about the body axes (kg·m²).
    pub inertia_kg_m2: [f64; 3],
    /// Distance from the centre to each rotor axis (m).
    pub arm_length_m: f64,
    /// Rotor thrust = k_f · ω² (N per (rad/s)²).
    pub thrust_coefficient: f64,
    /// Rotor drag moment = k_m · ω² (N·m per (rad/s)²).
    pub moment_coefficient: f64,
    /// Maximum rotor speed (rad/s).
    pub max_rotor_speed_rad_s: f64,
    /// Rotor links of the URDF and spin directions (+1 counter-clockwise seen from above, −1 clockwise).
    pub rotors: Vec<Rotor>,
    /// Stated thrust-to-weight ratio (checked against the coefficients on load).
    pub thrust_to_weight: f64,
    /// Largest tilt of the thrust from vertical a primitive may need (rad).
    pub max_tilt_rad: f64,
    /// Linear drag coefficient (N per m/s).
    pub linear_drag_n_per_m_s: f64,
    /// Fraction of the maximum thrust kept for attitude control (0…1).
    pub thrust_reserve: f64,
    /// Gravity (m/s²).
    pub gravity_m_s2: f64,
}

/// A rotor of the sidecar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rotor {
    /// Link name in the URDF.
    pub link: String,
    /// +1 counter-clockwise, −1 clockwise (seen from above).
    pub spin: i8,
}

/// `assets/robots/quadrotor.json`.
pub const QUADROTOR_JSON: &str = include_str!("../../../assets/robots/quadrotor.json");

impl QuadrotorParams {
    /// Parses and checks a sidecar; `origin` names it in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<QuadrotorParams> {
        let p: QuadrotorParams = serde_json::from_str(text)
            .map_err(|e| RobotError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        let positive = [
            ("mass_kg", p.mass_kg),
            ("arm_length_m", p.arm_length_m),
            ("thrust_coefficient", p.thrust_coefficient),
            ("moment_coefficient", p.moment_coefficient),
            ("max_rotor_speed_rad_s", p.max_rotor_speed_rad_s),
            ("max_tilt_rad", p.max_tilt_rad),
            ("gravity_m_s2", p.gravity_m_s2),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(RobotError::Invalid(format!(
                    "{origin}: {name} = {v}, expected a positive number"
                )));
            }
        }
        let drag_ok = p.linear_drag_n_per_m_s.is_finite() && p.linear_drag_n_per_m_s >= 0.0;
        if !drag_ok || !(0.0..1.0).contains(&p.thrust_reserve) {
            return Err(RobotError::Invalid(format!(
                "{origin}: thrust_reserve must be in [0, 1) and linear_drag_n_per_m_s >= 0"
            )));
        }
        if p.rotors.len() != 4 || p.rotors.iter().map(|r| i32::from(r.spin)).sum::<i32>() != 0 {
            return Err(RobotError::Invalid(format!("{origin}: expected 4 rotors, two spinning each way")));
        }
        let twr = p.max_thrust() / p.weight();
        if (twr - p.thrust_to_weight).abs() > 1e-3 * twr {
            return Err(RobotError::Invalid(format!(
                "{origin}: thrust_to_weight {} disagrees with 4·k_f·ω_max²/(m·g) = {twr:.4}",
                p.thrust_to_weight
            )));
        }
        Ok(p)
    }

    /// Weight m·g (N).
    pub fn weight(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2
    }

    /// Maximum total thrust 4·k_f·ω_max² (N).
    pub fn max_thrust(&self) -> f64 {
        4.0 * self.thrust_coefficient * self.max_rotor_speed_rad_s * self.max_rotor_speed_rad_s
    }

    /// Rotor speed at hover (rad/s).
    pub fn hover_rotor_speed(&self) -> f64 {
        (self.weight() / (4.0 * self.thrust_coefficient)).sqrt()
    }

    /// Total thrust needed to produce force `f` and the rotor speed each of four equal rotors needs.
    pub fn rotor_speed_for_thrust(&self, thrust: f64) -> f64 {
        (thrust.max(0.0) / (4.0 * self.thrust_coefficient)).sqrt()
    }
}

/// The quadrotor of `assets/robots/quadrotor.json`.
pub fn quadrotor_params() -> Result<QuadrotorParams> {
    QuadrotorParams::from_json_str(QUADROTOR_JSON, "assets/robots/quadrotor.json")
}

/// Horizontal part of a primitive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Turn {
    /// Counter-clockwise arc.
    Left,
    /// Straight line.
    Straight,
    /// Clockwise arc.
    Right,
}

/// Vertical part of a primitive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Vertical {
    /// Constant altitude.
    Level,
    /// Climb at the climb rate.
    Climb,
    /// Descend at the climb rate.
    Descend,
}

/// One of the nine discrete actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Primitive {
    /// Horizontal turn.
    pub turn: Turn,
    /// Vertical motion.
    pub vertical: Vertical,
}

impl Primitive {
    /// All nine primitives: index = 3·vertical + turn, verticals (level, climb, descend) × turns
    /// (left, straight, right).
    pub fn all() -> [Primitive; 9] {
        let mut out = [Primitive { turn: Turn::Straight, vertical: Vertical::Level }; 9];
        for (vi, vertical) in [Vertical::Level, Vertical::Climb, Vertical::Descend].into_iter().enumerate() {
            for (ti, turn) in [Turn::Left, Turn::Straight, Turn::Right].into_iter().enumerate() {
                out[3 * vi + ti] = Primitive { turn, vertical };
            }
        }
        out
    }
}

/// Kinematic state: position (m, world, z up) and heading (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UavState {
    /// Position.
    pub position: DVec3,
    /// Heading about +z.
    pub yaw: f64,
}

/// Sizes of the primitives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrimitiveSet {
    /// Horizontal speed (m/s).
    pub speed: f64,
    /// Turning radius of the left/right arcs (m).
    pub turn_radius: f64,
    /// Vertical speed of climb/descend (m/s).
    pub climb_rate: f64,
    /// Duration of one primitive (s).
    pub duration: f64,
}

/// Force balance of a primitive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThrustCheck {
    /// Total thrust needed (N).
    pub thrust_n: f64,
    /// Tilt of the thrust from vertical (rad).
    pub tilt_rad: f64,
    /// Rotor speed needed with four equal rotors (rad/s).
    pub rotor_speed_rad_s: f64,
    /// Usable thrust (1 − reserve)·T_max (N).
    pub usable_thrust_n: f64,
    /// True when thrust and tilt are within limits.
    pub feasible: bool,
}

impl PrimitiveSet {
    fn yaw_rate(&self, turn: Turn) -> f64 {
        match turn {
            Turn::Left => self.speed / self.turn_radius,
            Turn::Straight => 0.0,
            Turn::Right => -self.speed / self.turn_radius,
        }
    }

    fn vz(&self, vertical: Vertical) -> f64 {
        match vertical {
            Vertical::Level => 0.0,
            Vertical::Climb => self.climb_rate,
            Vertical::Descend => -self.climb_rate,
        }
    }

    /// State after flying `prim` for `t` seconds from `s` (exact helix).
    pub fn advance(&self, s: UavState, prim: Primitive, t: f64) -> UavState {
        let p2 = crate::drive::integrate(
            crate::drive::Pose2::new(s.position.x, s.position.y, s.yaw),
            self.speed,
            self.yaw_rate(prim.turn),
            t,
        );
        UavState { position: DVec3::new(p2.x, p2.y, s.position.z + self.vz(prim.vertical) * t), yaw: p2.yaw }
    }

    /// State after one full primitive.
    pub fn apply(&self, s: UavState, prim: Primitive) -> UavState {
        self.advance(s, prim, self.duration)
    }

    /// `n + 1` evenly spaced states along the primitive (for collision checks).
    pub fn samples(&self, s: UavState, prim: Primitive, n: usize) -> Vec<UavState> {
        let n = n.max(1);
        (0..=n).map(|k| self.advance(s, prim, self.duration * k as f64 / n as f64)).collect()
    }

    /// Steady-state thrust needed by `prim` (heading-independent).
    pub fn thrust_check(&self, params: &QuadrotorParams, prim: Primitive) -> ThrustCheck {
        let w = self.yaw_rate(prim.turn);
        // Body heading along +x: velocity (v, 0, vz); centripetal acceleration along ±y.
        let vel = DVec3::new(self.speed, 0.0, self.vz(prim.vertical));
        let acc = DVec3::new(0.0, self.speed * w, 0.0);
        let force = params.mass_kg * (acc + DVec3::new(0.0, 0.0, params.gravity_m_s2))
            + params.linear_drag_n_per_m_s * vel;
        let thrust = force.length();
        let tilt = (force.z / thrust).clamp(-1.0, 1.0).acos();
        let usable = (1.0 - params.thrust_reserve) * params.max_thrust();
        ThrustCheck {
            thrust_n: thrust,
            tilt_rad: tilt,
            rotor_speed_rad_s: params.rotor_speed_for_thrust(thrust),
            usable_thrust_n: usable,
            feasible: thrust <= usable && tilt <= params.max_tilt_rad,
        }
    }

    /// Checks that the sizes are sane and every primitive is feasible; the error names the first that is not.
    pub fn check_feasible(&self, params: &QuadrotorParams) -> Result<[ThrustCheck; 9]> {
        let sane = [self.speed, self.turn_radius, self.duration].iter().all(|v| v.is_finite() && *v > 0.0)
            && self.climb_rate.is_finite()
            && self.climb_rate >= 0.0;
        if !sane {
            return Err(RobotError::Invalid(format!(
                "primitive set {self:?}: speed, turn_radius and duration must be positive, climb_rate >= 0"
            )));
        }
        let mut out = [self.thrust_check(params, Primitive::all()[0]); 9];
        for (k, prim) in Primitive::all().into_iter().enumerate() {
            let c = self.thrust_check(params, prim);
            if !c.feasible {
                return Err(RobotError::Invalid(format!(
                    "primitive {prim:?} needs {:.2} N at {:.1}° tilt; usable thrust {:.2} N, max tilt {:.1}°",
                    c.thrust_n,
                    c.tilt_rad.to_degrees(),
                    c.usable_thrust_n,
                    params.max_tilt_rad.to_degrees()
                )));
            }
            out[k] = c;
        }
        Ok(out)
    }
}
