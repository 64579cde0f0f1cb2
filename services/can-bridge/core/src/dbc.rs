//! The CAN layout, read from the DBC file at start-up (the single source of the layout):
//! message ids, lengths and signal bit positions, scaling and ranges.

use can_dbc::{
    AttributeDefinition, AttributeValue, AttributeValueType, ByteOrder, Comment, Dbc, MessageId,
    NumericValue, ValueDescription, ValueType,
};

/// Why a DBC cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbcLoadError {
    #[error("DBC parse error: {0}")]
    Parse(String),
    #[error("DBC lacks message {0}")]
    MissingMessage(String),
    #[error("DBC message {message} lacks signal {signal}")]
    MissingSignal { message: String, signal: String },
    #[error("DBC message {0}: only classic 8-byte frames are supported")]
    Length(String),
    #[error("DBC message {message} signal {signal}: its bits do not lie within the 8-byte frame")]
    SignalOutsideFrame { message: String, signal: String },
}

/// Why a value cannot be encoded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("{signal}: {value} is not finite or outside [{min}, {max}]")]
    OutOfRange {
        signal: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// One signal's place and scaling, and what the DBC says of it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SignalLayout {
    pub name: String,
    pub start_bit: u32,
    pub size: u32,
    pub little_endian: bool,
    pub signed: bool,
    pub factor: f64,
    pub offset: f64,
    pub min: f64,
    pub max: f64,
    /// The physical unit ("" for a flag, a counter or an enumeration).
    pub unit: String,
    /// Its `CM_ SG_` comment.
    pub comment: Option<String>,
    /// Its `VAL_` table: raw value → name (an enumeration or a flag's states).
    pub values: Vec<(i64, String)>,
}

fn numeric(v: &NumericValue) -> f64 {
    match v {
        NumericValue::Uint(u) => *u as f64,
        NumericValue::Int(i) => *i as f64,
        NumericValue::Double(d) => *d,
    }
}

fn message_attribute<'a>(dbc: &'a Dbc, id: MessageId, name: &str) -> Option<&'a AttributeValue> {
    dbc.attribute_values_message
        .iter()
        .find(|a| a.message_id == id && a.name == name)
        .map(|a| &a.value)
}

/// `GenMsgSendType`'s value as the name its ENUM definition gives it.
fn send_type(dbc: &Dbc, id: MessageId) -> Option<String> {
    let index = match message_attribute(dbc, id, "GenMsgSendType")? {
        AttributeValue::Uint(u) => *u as usize,
        AttributeValue::Int(i) => usize::try_from(*i).ok()?,
        AttributeValue::String(s) => return Some(s.clone()),
        AttributeValue::Double(_) => return None,
    };
    dbc.attribute_definitions.iter().find_map(|d| match d {
        AttributeDefinition::Message(name, AttributeValueType::Enum(names))
            if name == "GenMsgSendType" =>
        {
            names.get(index).cloned()
        }
        _ => None,
    })
}

fn signal_comment(dbc: &Dbc, id: MessageId, signal: &str) -> Option<String> {
    dbc.comments.iter().find_map(|c| match c {
        Comment::Signal {
            message_id,
            name,
            comment,
        } if *message_id == id && name == signal => Some(comment.clone()),
        _ => None,
    })
}

fn value_table(dbc: &Dbc, id: MessageId, signal: &str) -> Vec<(i64, String)> {
    dbc.value_descriptions
        .iter()
        .find_map(|v| match v {
            ValueDescription::Signal {
                message_id,
                name,
                value_descriptions,
            } if *message_id == id && name == signal => Some(
                value_descriptions
                    .iter()
                    .map(|d| (d.id, d.description.clone()))
                    .collect(),
            ),
            _ => None,
        })
        .unwrap_or_default()
}

impl SignalLayout {
    /// The signal as one field of the frame read as a 64-bit integer: the little-endian
    /// reading for an Intel signal, the big-endian one for a Motorola signal (whose bits, in
    /// the DBC's sawtooth numbering, run without a gap there); the shift of its least
    /// significant bit and its mask. None when it does not lie within the frame (a
    /// [`Layout`] refuses such a signal).
    fn field(&self) -> Option<(u32, u64)> {
        if self.size == 0 || self.size > 64 || self.start_bit >= 64 {
            return None;
        }
        let mask = u64::MAX >> (64 - self.size);
        let lsb = if self.little_endian {
            (self.start_bit + self.size <= 64).then_some(self.start_bit)
        } else {
            // the MSB's place in the big-endian reading: byte b is bits 8 (7 − b) ..
            let msb = (7 - self.start_bit / 8) * 8 + self.start_bit % 8;
            (msb + 1).checked_sub(self.size)
        }?;
        Some((lsb, mask))
    }

    /// The frame as one integer, in the reading of this signal's byte order.
    fn word(&self, data: &[u8; 8]) -> u64 {
        if self.little_endian {
            u64::from_le_bytes(*data)
        } else {
            u64::from_be_bytes(*data)
        }
    }

    /// The raw integer in `data` (sign-extended for a signed signal; 0 for a signal outside
    /// the frame).
    pub fn decode_raw(&self, data: &[u8; 8]) -> i64 {
        let Some((lsb, mask)) = self.field() else {
            return 0;
        };
        let raw = (self.word(data) >> lsb) & mask;
        if self.signed {
            // the sign bit to bit 63, then an arithmetic shift back
            ((raw << (64 - self.size)) as i64) >> (64 - self.size)
        } else {
            raw as i64
        }
    }

    /// Raw integer → physical value.
    pub fn decode(&self, data: &[u8; 8]) -> f64 {
        self.decode_raw(data) as f64 * self.factor + self.offset
    }

    /// The decoded value, if it lies within the DBC's [min, max] (half a step of slack).
    pub fn decode_in_range(&self, data: &[u8; 8]) -> Option<f64> {
        let v = self.decode(data);
        let slack = 0.5 * self.factor.abs();
        (v >= self.min - slack && v <= self.max + slack).then_some(v)
    }

    /// The raw value its `VAL_` table names `name` (e.g. a signal's "SNA").
    pub fn raw_named(&self, name: &str) -> Option<i64> {
        self.values.iter().find(|(_, n)| n == name).map(|(v, _)| *v)
    }

    /// Write a raw integer (e.g. a `VAL_` entry) into `data` (nothing for a signal outside
    /// the frame).
    pub fn encode_raw(&self, data: &mut [u8; 8], raw: i64) {
        let Some((lsb, mask)) = self.field() else {
            return;
        };
        let word = (self.word(data) & !(mask << lsb)) | ((raw as u64 & mask) << lsb);
        *data = if self.little_endian {
            word.to_le_bytes()
        } else {
            word.to_be_bytes()
        };
    }

    /// Physical value → raw bits written into `data` (rounded to the nearest step).
    pub fn encode(
        &self,
        data: &mut [u8; 8],
        value: f64,
        name: &'static str,
    ) -> Result<(), EncodeError> {
        if !value.is_finite() || value < self.min - 1e-9 || value > self.max + 1e-9 {
            return Err(EncodeError::OutOfRange {
                signal: name,
                value,
                min: self.min,
                max: self.max,
            });
        }
        self.encode_raw(data, ((value - self.offset) / self.factor).round() as i64);
        Ok(())
    }
}

/// One message's id and signals, its sender and cycle time.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageLayout {
    pub name: String,
    pub id: u32,
    pub extended: bool,
    pub signals: Vec<SignalLayout>,
    /// The node that sends it (`BO_ … : 8 SENDER`).
    pub sender: String,
    /// `GenMsgCycleTime`, ms (None: not given).
    pub cycle_ms: Option<u32>,
    /// `GenMsgSendType`, by its name in the attribute's definition (`Cyclic`, …).
    pub send_type: Option<String>,
    /// Its `CM_ BO_` comment.
    pub comment: Option<String>,
}

impl MessageLayout {
    pub fn signal(&self, name: &str) -> Option<&SignalLayout> {
        self.signals.iter().find(|s| s.name == name)
    }
}

/// All messages of a DBC.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub messages: Vec<MessageLayout>,
}

impl Layout {
    /// Parse DBC text.
    pub fn parse(text: &str) -> Result<Self, DbcLoadError> {
        let dbc = Dbc::try_from(text).map_err(|e| DbcLoadError::Parse(format!("{e:?}")))?;
        let mut messages = Vec::new();
        for m in &dbc.messages {
            if m.size != 8 {
                return Err(DbcLoadError::Length(m.name.clone()));
            }
            let (id, extended) = match m.id {
                MessageId::Standard(i) => (u32::from(i), false),
                MessageId::Extended(i) => (i, true),
            };
            let signals: Vec<SignalLayout> = m
                .signals
                .iter()
                .map(|s| SignalLayout {
                    name: s.name.clone(),
                    start_bit: s.start_bit as u32,
                    size: s.size as u32,
                    little_endian: s.byte_order == ByteOrder::LittleEndian,
                    signed: s.value_type == ValueType::Signed,
                    factor: s.factor,
                    offset: s.offset,
                    min: numeric(&s.min),
                    max: numeric(&s.max),
                    unit: s.unit.clone(),
                    comment: signal_comment(&dbc, m.id, &s.name),
                    values: value_table(&dbc, m.id, &s.name),
                })
                .collect();
            if let Some(s) = signals.iter().find(|s| s.field().is_none()) {
                return Err(DbcLoadError::SignalOutsideFrame {
                    message: m.name.clone(),
                    signal: s.name.clone(),
                });
            }
            messages.push(MessageLayout {
                name: m.name.clone(),
                id,
                extended,
                signals,
                sender: m.transmitter.clone().unwrap_or_default(),
                cycle_ms: message_attribute(&dbc, m.id, "GenMsgCycleTime").and_then(|v| match v {
                    AttributeValue::Uint(u) => u32::try_from(*u).ok(),
                    AttributeValue::Int(i) => u32::try_from(*i).ok(),
                    _ => None,
                }),
                send_type: send_type(&dbc, m.id),
                comment: dbc.comments.iter().find_map(|c| match c {
                    Comment::Message { id, comment } if *id == m.id => Some(comment.clone()),
                    _ => None,
                }),
            });
        }
        Ok(Self { messages })
    }

    pub fn message(&self, name: &str) -> Result<&MessageLayout, DbcLoadError> {
        self.messages
            .iter()
            .find(|m| m.name == name)
            .ok_or_else(|| DbcLoadError::MissingMessage(name.to_string()))
    }

    pub fn by_id(&self, id: u32) -> Option<&MessageLayout> {
        self.messages.iter().find(|m| m.id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl SignalLayout {
        /// Bit positions (0 = bit 0 of byte 0) from least to most significant.
        fn bits(&self) -> impl Iterator<Item = u32> + '_ {
            (0..self.size).map(move |k| {
                if self.little_endian {
                    self.start_bit + k
                } else {
                    // Motorola: start bit is the MSB in the DBC's sawtooth numbering
                    let msb = self.start_bit;
                    let mut pos = msb;
                    for _ in 0..(self.size - 1 - k) {
                        pos = if pos.is_multiple_of(8) {
                            pos + 15
                        } else {
                            pos - 1
                        };
                    }
                    pos
                }
            })
        }
    }

    /// The reading of the frame as one integer equals the DBC's definition bit by bit (bit k
    /// of the raw value at the k-th position of [`SignalLayout::bits`]), for every place and
    /// size that fits the frame, in both byte orders, signed and unsigned.
    #[test]
    fn the_word_reading_equals_the_bit_by_bit_definition() {
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let mut checked = 0;
        for little_endian in [true, false] {
            for start_bit in 0..64 {
                for size in 1..=64 {
                    for signed in [false, true] {
                        let s = SignalLayout {
                            start_bit,
                            size,
                            little_endian,
                            signed,
                            ..Default::default()
                        };
                        let positions: Vec<u32> = s.bits().collect();
                        let outside = positions.iter().any(|p| *p >= 64);
                        assert_eq!(s.field().is_none(), outside, "{s:?}");
                        if outside {
                            continue;
                        }
                        let data = next().to_le_bytes();
                        let mut raw: u64 = 0;
                        for (k, pos) in positions.iter().enumerate() {
                            raw |= u64::from((data[(pos / 8) as usize] >> (pos % 8)) & 1) << k;
                        }
                        let want = if signed && raw >> (size - 1) & 1 == 1 {
                            (i128::from(raw) - (1i128 << size)) as i64
                        } else {
                            raw as i64
                        };
                        assert_eq!(s.decode_raw(&data), want, "{s:?}");
                        // writing sets exactly the signal's bits and keeps the others
                        let value = next() as i64;
                        let mut written = data;
                        s.encode_raw(&mut written, value);
                        for bit in 0..64u32 {
                            let got = written[(bit / 8) as usize] >> (bit % 8) & 1;
                            let want = match positions.iter().position(|p| *p == bit) {
                                Some(k) => (value as u64 >> k & 1) as u8,
                                None => data[(bit / 8) as usize] >> (bit % 8) & 1,
                            };
                            assert_eq!(got, want, "{s:?} bit {bit}");
                        }
                        checked += 1;
                    }
                }
            }
        }
        // Intel: 64 + 63 + … + 1 places; Motorola as many, twice (signed and not)
        assert_eq!(checked, 2 * 2 * (64 * 65 / 2));
    }

    /// A signal whose bits leave the 8-byte frame is refused at load, named.
    #[test]
    fn a_signal_outside_the_frame_is_refused() {
        let dbc = |sg: &str| {
            format!("VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ 256 M: 8 A\n {sg}\n")
        };
        let fits = Layout::parse(&dbc(r#"SG_ X : 48|16@1+ (1,0) [0|65535] "" A"#));
        assert_eq!(fits.map(|l| l.messages[0].signals[0].size), Ok(16));
        for sg in [
            r#"SG_ X : 60|16@1+ (1,0) [0|65535] "" A"#,
            r#"SG_ X : 58|16@0+ (1,0) [0|65535] "" A"#,
        ] {
            assert_eq!(
                Layout::parse(&dbc(sg)),
                Err(DbcLoadError::SignalOutsideFrame {
                    message: "M".into(),
                    signal: "X".into()
                }),
                "{sg}"
            );
        }
    }
}
