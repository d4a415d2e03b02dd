//! The two generators of the crate: [`code_enum!`] for the wire-code enums and
//! [`tick_record!`] for [`crate::TickRecord`] and its field table.

/// Declares a `#[repr(u8)]` wire-code enum whose codes are `0, 1, 2, ...` in order, each
/// variant with the snake_case name the log writes, and generates `ALL`, `NAMES`, `name()`,
/// `TryFrom<u8>` (error [`crate::UnknownCode`]), `Display` (the name) and `From<Self> for u8`.
/// Attributes before the enum (docs, extra derives, `cfg_attr`) and before each variant (docs,
/// `#[default]`) are kept. A code out of order fails the build.
///
/// ```text
/// code_enum! {
///     /// The branch of eq 8 in use.
///     #[derive(Default)]
///     pub enum FatigueModeCode {
///         /// `E < M_th`: recovery.
///         #[default]
///         Recovery = 0 => "recovery",
///         /// `E >= M_th`: fatigue.
///         Fatigue = 1 => "fatigue",
///     }
/// }
/// ```
macro_rules! code_enum {
    (
        $(#[$meta:meta])*
        pub enum $Enum:ident {
            $(
                $(#[$vmeta:meta])*
                $Variant:ident = $code:literal => $name:literal
            ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(u8)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $Enum {
            $( $(#[$vmeta])* $Variant = $code, )+
        }

        impl $Enum {
            #[doc = concat!("Every `", stringify!($Enum), "`, in code order: `ALL[c]` has code `c`.")]
            pub const ALL: [Self; [$($code),+].len()] = [$(Self::$Variant),+];

            #[doc = concat!("The names of [`", stringify!($Enum), "::ALL`], in code order: `NAMES[c]` is the name of code `c`.")]
            pub const NAMES: [&'static str; [$($code),+].len()] = [$($name),+];

            /// The snake_case name the log writes for this code.
            pub const fn name(self) -> &'static str {
                match self {
                    $( Self::$Variant => $name, )+
                }
            }
        }

        // `TryFrom` and the names index by code: the codes must be 0, 1, 2, ... in order.
        const _: () = {
            let mut i = 0;
            while i < $Enum::ALL.len() {
                assert!($Enum::ALL[i] as usize == i, concat!("the codes of ", stringify!($Enum), " must be 0, 1, 2, ... in order"));
                i += 1;
            }
        };

        impl TryFrom<u8> for $Enum {
            type Error = $crate::UnknownCode;

            fn try_from(code: u8) -> Result<Self, Self::Error> {
                Self::ALL.get(usize::from(code)).copied().ok_or($crate::UnknownCode { type_name: stringify!($Enum), code })
            }
        }

        impl core::fmt::Display for $Enum {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl From<$Enum> for u8 {
            fn from(value: $Enum) -> u8 {
                value as u8
            }
        }
    };
}

/// Declares [`crate::TickRecord`] from its field table and generates, from that one list: the
/// struct (fields in table order, with their docs and the struct's attributes), `Default`
/// (every field zero unless the entry gives `= value`), [`crate::TickRecord::FIELDS`] (each
/// field's name, type, docs, layout and [`crate::Logged`] placement, with accessors) and
/// [`crate::TickRecord::floats_mut`].
///
/// An entry is a struct field followed by `=> [how it is logged]`:
///
/// ```text
/// /// Docs: the struct's docs and the log's description of the field (with its unit).
/// pub name: Type => [Channel position "json_key" shape],
/// pub name: Type = default => [...],    // a default other than zero
/// ```
///
/// `[every "key"]` is in every tick channel, `[message_time]` is the message time,
/// `[unlogged]` is not logged. `Channel` is a [`crate::Channel`] variant; `position` (1, 2, ...)
/// orders the fields of one channel's message; `shape` is one of `number`, `integer`,
/// `count(MAX)`, `vec3`, `wrench`, `by_joint_name(count_field)`, `first(count_field)`,
/// `code(CodeEnum)`, `bits("names_key")`, `readings(angles|times|statuses)` ([`crate::Shape`]),
/// optionally followed by `optional` (absent from the logs of older writers, read as 0).
macro_rules! tick_record {
    (
        $(#[$meta:meta])*
        pub struct TickRecord {
            $(
                $(#[doc = $doc:literal])*
                pub $field:ident : $ty:ty $(= $default:expr)? => [$($log:tt)*]
            ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        pub struct TickRecord {
            $( $(#[doc = $doc])* pub $field: $ty, )+
        }

        impl Default for TickRecord {
            fn default() -> Self {
                Self { $( $field: field_default!($ty $(, $default)?), )+ }
            }
        }

        impl TickRecord {
            /// The field table: every field once, in declaration (layout) order, with its type,
            /// docs, place in the layout and where and how the log writes it. The log's
            /// encoder, JSON Schemas and reader are driven by it.
            pub const FIELDS: &'static [$crate::Field] = &[
                $(
                    $crate::Field {
                        name: stringify!($field),
                        ty: stringify!($ty),
                        doc: concat!($($doc),*),
                        elem: <$ty as $crate::fields::FieldType>::ELEM,
                        len: <$ty as $crate::fields::FieldType>::LEN,
                        offset: core::mem::offset_of!(TickRecord, $field),
                        size: core::mem::size_of::<$ty>(),
                        logged: field_logged!($($log)*),
                        get: |r: &TickRecord| $crate::fields::FieldType::values(&r.$field),
                        get_mut: |r: &mut TickRecord| $crate::fields::FieldType::values_mut(&mut r.$field),
                    },
                )+
            ];

            /// Like [`Self::floats`], mutable.
            pub fn floats_mut(&mut self) -> [&mut [f64]; $crate::FLOAT_FIELD_COUNT] {
                let mut out: [&mut [f64]; $crate::FLOAT_FIELD_COUNT] = core::array::from_fn(|_| &mut [][..]);
                let mut slots = out.iter_mut();
                $(
                    if let $crate::ValuesMut::F64(values) = $crate::fields::FieldType::values_mut(&mut self.$field)
                        && let Some(slot) = slots.next()
                    {
                        *slot = values;
                    }
                )+
                out
            }
        }
    };
}

/// The default of a table entry: its `= value`, else zero.
macro_rules! field_default {
    ($ty:ty) => {
        <$ty as $crate::fields::FieldType>::ZERO
    };
    ($ty:ty, $default:expr) => {
        $default
    };
}

/// The [`crate::Logged`] of a table entry's `[...]`.
macro_rules! field_logged {
    (every $key:literal) => {
        $crate::Logged::EveryChannel { key: $key }
    };
    (message_time) => {
        $crate::Logged::MessageTime
    };
    (unlogged) => {
        $crate::Logged::No
    };
    ($channel:ident $position:literal $key:literal $shape:ident $(($($arg:tt)*))? $($flag:ident)?) => {
        $crate::Logged::In($crate::Placement {
            channel: $crate::Channel::$channel,
            position: $position,
            key: $key,
            shape: field_shape!($key, $shape $(($($arg)*))?),
            optional: field_optional!($($flag)?),
        })
    };
}

/// The [`crate::Shape`] of a table entry.
macro_rules! field_shape {
    ($key:literal, number) => {
        $crate::Shape::Number
    };
    ($key:literal, integer) => {
        $crate::Shape::Integer
    };
    ($key:literal, count($max:expr)) => {
        $crate::Shape::Count { max: $max }
    };
    ($key:literal, vec3) => {
        $crate::Shape::Vec3
    };
    ($key:literal, wrench) => {
        $crate::Shape::Wrench
    };
    ($key:literal, by_joint_name($count:ident)) => {
        $crate::Shape::ByJointName { count: field_counter!($count) }
    };
    ($key:literal, first($count:ident)) => {
        $crate::Shape::First { count: field_counter!($count) }
    };
    ($key:literal, code($Enum:ident)) => {
        $crate::Shape::Code { code_key: concat!($key, "_code"), names: &$crate::$Enum::NAMES }
    };
    ($key:literal, bits($names_key:literal)) => {
        $crate::Shape::Bits { names_key: $names_key }
    };
    ($key:literal, readings(angles)) => {
        $crate::Shape::Readings($crate::Reading::Angles)
    };
    ($key:literal, readings(times)) => {
        $crate::Shape::Readings($crate::Reading::Times)
    };
    ($key:literal, readings(statuses)) => {
        $crate::Shape::Readings($crate::Reading::Statuses)
    };
}

/// The [`crate::Counter`] of a `by_joint_name(count)` or `first(count)` entry.
macro_rules! field_counter {
    ($count:ident) => {
        $crate::Counter { field: stringify!($count), get: |r: &TickRecord| r.$count as usize }
    };
}

/// Whether a table entry is marked `optional`.
macro_rules! field_optional {
    () => {
        false
    };
    (optional) => {
        true
    };
}
