//! Typed physical quantities. Plain `f64` stops at the adapters (TraCI, config parsing, CSV);
//! inside the crate every length, time, speed and acceleration carries its unit in its type.
//!
//! All types are `#[serde(transparent)]`, so a TOML or JSON field `speed_mps = 1.5` reads
//! directly into a [`MetersPerSecond`].

use serde::{Deserialize, Serialize};
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

macro_rules! quantity {
    ($(#[$doc:meta])* $name:ident, $unit:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(pub f64);

        impl $name {
            /// The zero quantity.
            pub const ZERO: Self = Self(0.0);
            /// The unit symbol, for messages and CSV headers.
            pub const UNIT: &'static str = $unit;
            /// The raw value in SI units.
            #[inline]
            pub fn get(self) -> f64 { self.0 }
            /// Absolute value.
            #[inline]
            pub fn abs(self) -> Self { Self(self.0.abs()) }
            /// Smaller of two quantities.
            #[inline]
            pub fn min(self, o: Self) -> Self { Self(self.0.min(o.0)) }
            /// Larger of two quantities.
            #[inline]
            pub fn max(self, o: Self) -> Self { Self(self.0.max(o.0)) }
            /// Whether the value is finite (not NaN or infinite).
            #[inline]
            pub fn is_finite(self) -> bool { self.0.is_finite() }
        }
        impl Add for $name { type Output = Self; #[inline] fn add(self, o: Self) -> Self { Self(self.0 + o.0) } }
        impl Sub for $name { type Output = Self; #[inline] fn sub(self, o: Self) -> Self { Self(self.0 - o.0) } }
        impl AddAssign for $name { #[inline] fn add_assign(&mut self, o: Self) { self.0 += o.0 } }
        impl SubAssign for $name { #[inline] fn sub_assign(&mut self, o: Self) { self.0 -= o.0 } }
        impl Neg for $name { type Output = Self; #[inline] fn neg(self) -> Self { Self(-self.0) } }
        impl Mul<f64> for $name { type Output = Self; #[inline] fn mul(self, k: f64) -> Self { Self(self.0 * k) } }
        impl Div<f64> for $name { type Output = Self; #[inline] fn div(self, k: f64) -> Self { Self(self.0 / k) } }
        impl Div for $name { type Output = f64; #[inline] fn div(self, o: Self) -> f64 { self.0 / o.0 } }
        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{} {}", self.0, $unit)
            }
        }
    };
}

quantity!(
    /// A length or distance in metres.
    Meters, "m");
quantity!(
    /// A duration or point in time in seconds.
    Seconds, "s");
quantity!(
    /// A speed in metres per second.
    MetersPerSecond, "m/s");
quantity!(
    /// An acceleration in metres per second squared.
    MetersPerSecond2, "m/s^2");
quantity!(
    /// An angle in radians.
    Radians, "rad");

impl Div<Seconds> for Meters {
    type Output = MetersPerSecond;
    #[inline]
    fn div(self, t: Seconds) -> MetersPerSecond { MetersPerSecond(self.0 / t.0) }
}
impl Mul<Seconds> for MetersPerSecond {
    type Output = Meters;
    #[inline]
    fn mul(self, t: Seconds) -> Meters { Meters(self.0 * t.0) }
}
impl Div<Seconds> for MetersPerSecond {
    type Output = MetersPerSecond2;
    #[inline]
    fn div(self, t: Seconds) -> MetersPerSecond2 { MetersPerSecond2(self.0 / t.0) }
}
impl Mul<Seconds> for MetersPerSecond2 {
    type Output = MetersPerSecond;
    #[inline]
    fn mul(self, t: Seconds) -> MetersPerSecond { MetersPerSecond(self.0 * t.0) }
}

/// A point in the world frame (SUMO's network coordinates, metres; x east, y north).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point2 {
    /// East coordinate.
    pub x: Meters,
    /// North coordinate.
    pub y: Meters,
}

impl Point2 {
    /// A point from raw metre values.
    #[inline]
    pub fn new(x: f64, y: f64) -> Self { Self { x: Meters(x), y: Meters(y) } }
    /// Euclidean distance to another point.
    #[inline]
    pub fn dist(self, o: Point2) -> Meters {
        Meters((self.x.0 - o.x.0).hypot(self.y.0 - o.y.0))
    }
}
