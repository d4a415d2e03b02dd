//! The types of the field table, [`TickRecord::FIELDS`]: what a field is, where the log puts
//! it and in which JSON shape; typed access to a field's values; the table's consistency check.

use crate::{FLOAT_FIELD_COUNT, TickRecord, sensor};

/// The log channel of a tick field: the ten tick channels, in the order a tick writes them.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `/exo/joints`: joint positions (eq 1) and gravity.
    Joints,
    /// `/exo/wrenches`: the shoe wrenches (eq 2).
    Wrenches,
    /// `/exo/knee`: knee angle and torques (eqs 3-6).
    Knee,
    /// `/exo/activation`: estimated activation and its confidence (eq 18).
    Activation,
    /// `/exo/fatigue`: fatigue state (eq 8).
    Fatigue,
    /// `/exo/mfac`: the assistance law, its plan and solver statistics (eqs 19-30).
    Mfac,
    /// `/exo/actuator`: the force loop and motor.
    Actuator,
    /// `/exo/supervisor`: supervisor state and faults.
    Supervisor,
    /// `/exo/timing`: loop timing and log drops.
    Timing,
    /// `/exo/sensors`: the raw readings of the tick, the inputs of replay.
    Sensors,
}

impl Channel {
    /// Every tick channel, in the order a tick writes them (`ALL[c as usize] == c`).
    pub const ALL: [Channel; 10] = [
        Self::Joints,
        Self::Wrenches,
        Self::Knee,
        Self::Activation,
        Self::Fatigue,
        Self::Mfac,
        Self::Actuator,
        Self::Supervisor,
        Self::Timing,
        Self::Sensors,
    ];

    /// The MCAP topic.
    pub const fn topic(self) -> &'static str {
        match self {
            Self::Joints => "/exo/joints",
            Self::Wrenches => "/exo/wrenches",
            Self::Knee => "/exo/knee",
            Self::Activation => "/exo/activation",
            Self::Fatigue => "/exo/fatigue",
            Self::Mfac => "/exo/mfac",
            Self::Actuator => "/exo/actuator",
            Self::Supervisor => "/exo/supervisor",
            Self::Timing => "/exo/timing",
            Self::Sensors => "/exo/sensors",
        }
    }

    /// The fields this channel's message holds, in message order (their
    /// [`Placement::position`]). The field [`Logged::EveryChannel`] (the tick) comes before
    /// them in every message and is not listed.
    pub fn fields(self) -> impl Iterator<Item = &'static Field> + Clone {
        (1..=u8::MAX).map_while(move |position| {
            TickRecord::FIELDS
                .iter()
                .find(|f| f.placement().is_some_and(|p| p.channel == self && p.position == position))
        })
    }
}

impl core::fmt::Display for Channel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.topic())
    }
}

/// The element type of a field (a scalar, or the element of an array).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elem {
    /// `u8`.
    U8,
    /// `u32`.
    U32,
    /// `u64`.
    U64,
    /// `f64`.
    F64,
}

/// One field of [`TickRecord`], as its table entry lists it.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    /// The Rust field name.
    pub name: &'static str,
    /// The Rust type, as written in the table (`[f64; MAX_HORIZON]`).
    pub ty: &'static str,
    /// The field's docs, lines joined (markdown; [`Self::description`] is the plain text).
    pub doc: &'static str,
    /// The element type.
    pub elem: Elem,
    /// Elements: 1 for a scalar, the array length otherwise.
    pub len: usize,
    /// Byte offset in the `#[repr(C)]` layout.
    pub offset: usize,
    /// Bytes.
    pub size: usize,
    /// Where and how the log writes it.
    pub logged: Logged,
    /// The field's values in `r` (a scalar is a one-element slice).
    pub get: fn(&TickRecord) -> Values<'_>,
    /// The field's values in `r`, mutable.
    pub get_mut: fn(&mut TickRecord) -> ValuesMut<'_>,
}

impl Field {
    /// Where the field is in a channel's message, if it is in one.
    pub fn placement(&self) -> Option<&Placement> {
        match &self.logged {
            Logged::In(placement) => Some(placement),
            _ => None,
        }
    }

    /// The docs as plain text for a log schema: one line, without markdown code and link
    /// marks and without the final period.
    pub fn description(&self) -> String {
        let text = self.doc.replace("[`", "").replace("`]", "").replace('`', "");
        let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
        text.strip_suffix('.').map(str::to_owned).unwrap_or(text)
    }
}

/// Where the log writes a field.
#[derive(Debug, Clone, Copy)]
pub enum Logged {
    /// In every tick channel's message, first, under `key`: the tick counter, which is how a
    /// reader puts the messages of one tick together.
    EveryChannel {
        /// The JSON key.
        key: &'static str,
    },
    /// As the log and publish time of every tick message (the session's start plus this, ns),
    /// not in the JSON.
    MessageTime,
    /// Not logged (reserved bytes, zero).
    No,
    /// In one channel's message.
    In(Placement),
}

/// A field's place in one channel's message.
#[derive(Debug, Clone, Copy)]
pub struct Placement {
    /// The channel.
    pub channel: Channel,
    /// Order in the channel's message: 1, 2, ... (after the tick); the positions of a channel's
    /// fields are exactly `1..=n`.
    pub position: u8,
    /// The JSON key (for [`Shape::Readings`], see [`Reading`]).
    pub key: &'static str,
    /// How the value is written.
    pub shape: Shape,
    /// Logs of older writers may lack the field; it then reads as 0.
    pub optional: bool,
}

/// How a field's value is written in its channel's message.
#[derive(Debug, Clone, Copy)]
pub enum Shape {
    /// An `f64` as a JSON number (`null` when not finite).
    Number,
    /// An unsigned integer.
    Integer,
    /// An unsigned integer counting the valid entries of other fields, at most `max`: written
    /// clamped to `max`, and a reader refuses more.
    Count {
        /// The largest valid count.
        max: usize,
    },
    /// `[f64; 3]` as `{"x", "y", "z"}`.
    Vec3,
    /// `[f64; 6]` (force, then torque) as `{"force": {x, y, z}, "torque": {x, y, z}}`.
    Wrench,
    /// The first `count` entries as an object keyed by joint name (the log's joint names,
    /// `q<i>` for unnamed joints).
    ByJointName {
        /// The field holding the count.
        count: Counter,
    },
    /// The first `count` entries as an array.
    First {
        /// The field holding the count.
        count: Counter,
    },
    /// A wire code (`u8`) as two keys: its name (`key`, `"unknown"` for a code without one)
    /// and the code itself (`code_key`).
    Code {
        /// The key of the code: the name's key with `_code` appended.
        code_key: &'static str,
        /// The names, by code (the enum's `NAMES`).
        names: &'static [&'static str],
    },
    /// Supervisor fault bits (`u32`, [`crate::FaultBit`]) as two keys: the bits (`key`) and the
    /// names of the set bits (`names_key`, [`crate::fault::names`]).
    Bits {
        /// The key of the names.
        names_key: &'static str,
    },
    /// Part of the per-device readings of `/exo/sensors` (see [`Reading`]).
    Readings(Reading),
}

/// A field that counts the valid entries of another.
#[derive(Debug, Clone, Copy)]
pub struct Counter {
    /// The counting field's name.
    pub field: &'static str,
    /// Its value in a record.
    pub get: fn(&TickRecord) -> usize,
}

/// The three fields that make up the device readings of `/exo/sensors`, one object per device
/// ([`sensor::KEYS`]), the IMUs grouped under the key of the [`Reading::Angles`] field:
/// `{"imu": {"thigh": {"yaw", "pitch", "roll", "time_ns", "status"}, ...}, "wrench_front":
/// {"time_ns", "status"}, ..., "actuator": {"status"}}`. A device has the entries its index
/// reaches in each field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// The IMUs' Euler angles, three per IMU ([`sensor::EULER_KEYS`]); the field's key groups
    /// the IMUs.
    Angles,
    /// Each device's timestamp, under the field's key.
    Times,
    /// Each device's status ([`crate::DeviceStatus`] code), under the field's key.
    Statuses,
}

/// A field's values (a scalar is a one-element slice).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Values<'a> {
    /// `u8` values.
    U8(&'a [u8]),
    /// `u32` values.
    U32(&'a [u32]),
    /// `u64` values.
    U64(&'a [u64]),
    /// `f64` values.
    F64(&'a [f64]),
}

impl Values<'_> {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Self::U8(v) => v.len(),
            Self::U32(v) => v.len(),
            Self::U64(v) => v.len(),
            Self::F64(v) => v.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `index` of an integer field, widened; `None` for an `f64` field or past the end.
    pub fn integer(&self, index: usize) -> Option<u64> {
        match self {
            Self::U8(v) => v.get(index).map(|&x| u64::from(x)),
            Self::U32(v) => v.get(index).map(|&x| u64::from(x)),
            Self::U64(v) => v.get(index).copied(),
            Self::F64(_) => None,
        }
    }

    /// Value `index` of an `f64` field; `None` for an integer field or past the end.
    pub fn float(&self, index: usize) -> Option<f64> {
        match self {
            Self::F64(v) => v.get(index).copied(),
            _ => None,
        }
    }
}

/// A field's values, mutable.
#[derive(Debug)]
pub enum ValuesMut<'a> {
    /// `u8` values.
    U8(&'a mut [u8]),
    /// `u32` values.
    U32(&'a mut [u32]),
    /// `u64` values.
    U64(&'a mut [u64]),
    /// `f64` values.
    F64(&'a mut [f64]),
}

impl ValuesMut<'_> {
    /// Sets value `index` of an integer field; false (nothing set) for an `f64` field, past
    /// the end, or a value the element type cannot hold.
    pub fn set_integer(&mut self, index: usize, value: u64) -> bool {
        fn set<T: TryFrom<u64>>(values: &mut [T], index: usize, value: u64) -> bool {
            match (values.get_mut(index), T::try_from(value)) {
                (Some(slot), Ok(value)) => {
                    *slot = value;
                    true
                }
                _ => false,
            }
        }
        match self {
            Self::U8(v) => set(v, index, value),
            Self::U32(v) => set(v, index, value),
            Self::U64(v) => set(v, index, value),
            Self::F64(_) => false,
        }
    }

    /// Sets value `index` of an `f64` field; false (nothing set) for an integer field or past
    /// the end.
    pub fn set_float(&mut self, index: usize, value: f64) -> bool {
        match self {
            Self::F64(v) => v.get_mut(index).map(|slot| *slot = value).is_some(),
            _ => false,
        }
    }
}

/// The types a table field may have: `u8`, `u32`, `u64`, `f64` and arrays of them.
pub(crate) trait FieldType {
    const ELEM: Elem;
    const LEN: usize;
    const ZERO: Self;
    fn values(&self) -> Values<'_>;
    fn values_mut(&mut self) -> ValuesMut<'_>;
}

/// The element types.
pub(crate) trait Scalar: Sized + Copy {
    const ELEM: Elem;
    const ZERO: Self;
    fn values(values: &[Self]) -> Values<'_>;
    fn values_mut(values: &mut [Self]) -> ValuesMut<'_>;
}

macro_rules! scalar {
    ($($ty:ty => $elem:ident, $zero:literal;)+) => {$(
        impl Scalar for $ty {
            const ELEM: Elem = Elem::$elem;
            const ZERO: Self = $zero;
            fn values(values: &[Self]) -> Values<'_> {
                Values::$elem(values)
            }
            fn values_mut(values: &mut [Self]) -> ValuesMut<'_> {
                ValuesMut::$elem(values)
            }
        }

        impl FieldType for $ty {
            const ELEM: Elem = Elem::$elem;
            const LEN: usize = 1;
            const ZERO: Self = $zero;
            fn values(&self) -> Values<'_> {
                Values::$elem(core::slice::from_ref(self))
            }
            fn values_mut(&mut self) -> ValuesMut<'_> {
                ValuesMut::$elem(core::slice::from_mut(self))
            }
        }
    )+};
}

scalar! {
    u8 => U8, 0;
    u32 => U32, 0;
    u64 => U64, 0;
    f64 => F64, 0.0;
}

impl<T: Scalar, const N: usize> FieldType for [T; N] {
    const ELEM: Elem = T::ELEM;
    const LEN: usize = N;
    const ZERO: Self = [T::ZERO; N];
    fn values(&self) -> Values<'_> {
        T::values(self)
    }
    fn values_mut(&mut self) -> ValuesMut<'_> {
        T::values_mut(self)
    }
}

/// Number of `f64` fields in `fields` (an array counts once).
pub(crate) const fn count_floats(fields: &[Field]) -> usize {
    let mut n = 0;
    let mut i = 0;
    while i < fields.len() {
        if matches!(fields[i].elem, Elem::F64) {
            n += 1;
        }
        i += 1;
    }
    n
}

/// The names of the `f64` fields, in table order.
pub(crate) const fn float_names() -> [&'static str; FLOAT_FIELD_COUNT] {
    let fields = TickRecord::FIELDS;
    let mut out = [""; FLOAT_FIELD_COUNT];
    let (mut i, mut n) = (0, 0);
    while i < fields.len() {
        if matches!(fields[i].elem, Elem::F64) && n < FLOAT_FIELD_COUNT {
            out[n] = fields[i].name;
            n += 1;
        }
        i += 1;
    }
    out
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

const fn is_integer(elem: Elem) -> bool {
    !matches!(elem, Elem::F64)
}

/// Whether `counter` names a `count(max)` field whose `max` is `len`.
const fn counts(fields: &[Field], counter: &Counter, len: usize) -> bool {
    let mut i = 0;
    while i < fields.len() {
        if str_eq(fields[i].name, counter.field) {
            return match &fields[i].logged {
                Logged::In(Placement { shape: Shape::Count { max }, .. }) => *max == len,
                _ => false,
            };
        }
        i += 1;
    }
    false
}

/// The first inconsistent entry of the table, as `(field, problem)`: a channel position that is
/// taken twice or leaves a gap, a shape that does not fit the field's type, a count that is not
/// a `count(len)` field, or not exactly one `every` field.
pub(crate) const fn check_table(fields: &[Field]) -> Option<(&'static str, &'static str)> {
    let mut every = 0;
    let mut i = 0;
    while i < fields.len() {
        let f = &fields[i];
        let fits = match &f.logged {
            Logged::EveryChannel { .. } => {
                every += 1;
                is_integer(f.elem) && f.len == 1
            }
            Logged::MessageTime => matches!(f.elem, Elem::U64) && f.len == 1,
            Logged::No => true,
            Logged::In(p) => {
                // Fields of the same channel: the position must be unique and within 1..=n.
                let (mut same_channel, mut same_position) = (0usize, 0usize);
                let mut j = 0;
                while j < fields.len() {
                    if let Logged::In(q) = &fields[j].logged
                        && q.channel as u8 == p.channel as u8
                    {
                        same_channel += 1;
                        if q.position == p.position {
                            same_position += 1;
                        }
                    }
                    j += 1;
                }
                if p.position == 0 || p.position as usize > same_channel || same_position != 1 {
                    return Some((f.name, "its position in its channel is 0, taken by another field or leaves a gap"));
                }
                match &p.shape {
                    Shape::Number => matches!(f.elem, Elem::F64) && f.len == 1,
                    Shape::Integer | Shape::Count { .. } => is_integer(f.elem) && f.len == 1,
                    Shape::Vec3 => matches!(f.elem, Elem::F64) && f.len == 3,
                    Shape::Wrench => matches!(f.elem, Elem::F64) && f.len == 6,
                    Shape::ByJointName { count } | Shape::First { count } => {
                        if !counts(fields, count, f.len) {
                            return Some((f.name, "its count is not a field logged as count(the field's length)"));
                        }
                        matches!(f.elem, Elem::F64)
                    }
                    Shape::Code { .. } => matches!(f.elem, Elem::U8) && f.len == 1,
                    Shape::Bits { .. } => matches!(f.elem, Elem::U32) && f.len == 1,
                    Shape::Readings(Reading::Angles) => {
                        matches!(f.elem, Elem::F64) && f.len == 3 * sensor::IMUS && matches!(p.channel, Channel::Sensors)
                    }
                    Shape::Readings(_) => f.len <= sensor::KEYS.len() && is_integer(f.elem) && matches!(p.channel, Channel::Sensors),
                }
            }
        };
        if !fits {
            return Some((f.name, "its shape does not fit its type"));
        }
        i += 1;
    }
    if every != 1 {
        return Some(("(table)", "exactly one field must be logged [every \"key\"] (the tick)"));
    }
    None
}

/// `TickRecord field `a`: b`, cut to 160 bytes, as a panic message of the compile-time check.
pub(crate) const fn message(a: &str, b: &str) -> ([u8; 160], usize) {
    let mut buf = [0u8; 160];
    let mut n = 0;
    let parts = [b"TickRecord field `", a.as_bytes(), b"`: ", b.as_bytes()];
    let mut k = 0;
    while k < parts.len() {
        let mut i = 0;
        while i < parts[k].len() && n < buf.len() {
            buf[n] = parts[k][i];
            n += 1;
            i += 1;
        }
        k += 1;
    }
    (buf, n)
}
