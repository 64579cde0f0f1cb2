//! candump log files (`candump -L` format, read by can-utils' canplayer and python-can):
//! `(1700000000.123456) vcan0 100#0102030405060708`.

use crate::codec::Frame;

/// One line of a candump log.
pub fn format_line(t_s: f64, iface: &str, f: &Frame) -> String {
    let id = if f.extended {
        format!("{:08X}", f.id)
    } else {
        format!("{:03X}", f.id)
    };
    let data: String = f.data.iter().map(|b| format!("{b:02X}")).collect();
    format!("({t_s:.6}) {iface} {id}#{data}")
}

/// Why a line is not a candump frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("candump line {line}: {reason}")]
pub struct ParseError {
    pub line: usize,
    pub reason: &'static str,
}

/// Parse one line: (time, interface, frame). Only classic 8-byte frames.
pub fn parse_line(text: &str, line: usize) -> Result<(f64, String, Frame), ParseError> {
    let err = |reason| ParseError { line, reason };
    let mut parts = text.split_whitespace();
    let t = parts.next().ok_or(err("empty"))?;
    let t: f64 = t
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or(err("no (timestamp)"))?
        .parse()
        .map_err(|_| err("bad timestamp"))?;
    let iface = parts.next().ok_or(err("no interface"))?.to_string();
    let (id, data) = parts
        .next()
        .ok_or(err("no frame"))?
        .split_once('#')
        .ok_or(err("no #"))?;
    let extended = id.len() > 3;
    let id = u32::from_str_radix(id, 16).map_err(|_| err("bad id"))?;
    if data.len() != 16 {
        return Err(err("only 8-byte frames are supported"));
    }
    let mut bytes = [0u8; 8];
    for (i, b) in bytes.iter_mut().enumerate() {
        *b = u8::from_str_radix(&data[2 * i..2 * i + 2], 16).map_err(|_| err("bad data"))?;
    }
    Ok((
        t,
        iface,
        Frame {
            id,
            extended,
            data: bytes,
        },
    ))
}
