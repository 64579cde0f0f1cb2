//! A model's variables as one table: `modelDescription.xml` is written from it and
//! `fmi2Get*`/`fmi2Set*` dispatch on it. A variable's value reference is its index; its start
//! value is what the model's `Io::default()` holds.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Input,
    Output,
    /// Fixed once initialisation ends.
    Parameter,
}

/// Where a variable lives in [`Io`], by FMI base type.
pub enum Access<Io> {
    Real(fn(&mut Io) -> &mut f64),
    Integer(fn(&mut Io) -> &mut i32),
    Boolean(fn(&mut Io) -> &mut bool),
    String(fn(&mut Io) -> &mut String),
}

impl<Io> Clone for Access<Io> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<Io> Copy for Access<Io> {}

impl<Io> Access<Io> {
    pub fn type_name(&self) -> &'static str {
        match self {
            Access::Real(_) => "Real",
            Access::Integer(_) => "Integer",
            Access::Boolean(_) => "Boolean",
            Access::String(_) => "String",
        }
    }
}

pub struct Var<Io> {
    pub name: &'static str,
    pub causality: Causality,
    /// SI unit as `UnitDefinitions` declares it ("" for none).
    pub unit: &'static str,
    pub description: &'static str,
    pub access: Access<Io>,
}

#[macro_export]
macro_rules! var {
    ($kind:ident, $name:literal, $c:ident, $unit:literal, |$io:ident| $place:expr, $desc:literal) => {
        $crate::table::Var {
            name: $name,
            causality: $crate::table::Causality::$c,
            unit: $unit,
            description: $desc,
            access: $crate::table::Access::$kind(|$io| &mut $place),
        }
    };
}

/// A Real variable of the vehicle state from its column in [`ddev_vehicle::columns`] (name,
/// unit, description, accessor), at `$state` in the model's `Io`; a model whose variable
/// means something narrower than the column says gives its own description.
#[macro_export]
macro_rules! state_var {
    ($c:ident, $col:expr, |$io:ident| $state:expr) => {
        $crate::state_var!($c, $col, |$io| $state, $col.description)
    };
    ($c:ident, $col:expr, |$io:ident| $state:expr, $desc:expr) => {
        $crate::table::Var {
            name: $col.name,
            causality: $crate::table::Causality::$c,
            unit: $col.unit,
            description: $desc,
            access: $crate::table::Access::Real(|$io| ($col.place)(&mut $state)),
        }
    };
}

/// A fingerprint of a model's table (names, types, causalities, order) and kind: the FMU's
/// GUID, so an archive whose `modelDescription.xml` was written for another table is refused.
pub fn guid<Io>(kind: &str, vars: &[Var<Io>]) -> String {
    fn fnv1a(seed: u64, bytes: &[u8]) -> u64 {
        bytes.iter().fold(seed, |h, b| {
            (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
        })
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in vars {
        h = fnv1a(h, v.name.as_bytes());
        h = fnv1a(h, v.access.type_name().as_bytes());
        h = fnv1a(h, &[v.causality as u8]);
    }
    let lo = h;
    let hi = fnv1a(h, kind.as_bytes());
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        lo >> 32,
        (lo >> 16) & 0xffff,
        lo & 0xffff,
        hi >> 48,
        hi & 0xffff_ffff_ffff
    )
}
