//! ROS 2 logs: an MCAP file given as `--imu` or `--odo` (found by its magic bytes),
//! one topic each (`--imu-topic`, `--odo-topic`, or the only topic of the right type).
//!
//! - IMU: `sensor_msgs/msg/Imu`, angular velocity (rad/s) and linear acceleration
//!   (m/s²) as instantaneous rates at `header.stamp`, in the message's frame, which
//!   REP 103 makes forward-left-up (unless [`ReadOptions::axes`], `--imu-axes`, says
//!   otherwise).
//! - Odometer: `nav_msgs/msg/Odometry` (`twist.twist.linear.x`, in the child frame,
//!   i.e. the vehicle's forward speed) or `geometry_msgs/msg/TwistStamped`
//!   (`twist.linear.x`).
//! - Messages are CDR-encoded (`message_encoding = "cdr"`, little- or big-endian);
//!   time is `header.stamp` (seconds and nanoseconds) in seconds.
//!
//! The rows then go through the same checks and grid as a CSV file's (`io::scan`).
//! The file is read whole into memory (the `mcap` crate reads from a byte slice), so
//! an MCAP input is capped at [`MAX_MCAP_BYTES`]; a log holding camera images
//! besides the IMU is better cut to the two topics first (`mcap filter`).

use std::collections::BTreeMap;

use super::scan::{Kind, Log, LogBuilder};
use super::{ImuAxes, ImuKind, IoError, OdoKind, ReadOptions};

/// The largest MCAP file read (bytes).
pub const MAX_MCAP_BYTES: u64 = 2 << 30;

/// The first bytes of every MCAP file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

const IMU_SCHEMA: &str = "sensor_msgs/msg/Imu";
const ODOMETRY_SCHEMA: &str = "nav_msgs/msg/Odometry";
const TWIST_SCHEMA: &str = "geometry_msgs/msg/TwistStamped";

/// Whether `path` is an MCAP file (by its magic bytes; standard input is not).
pub(super) fn is_mcap(path: &str) -> bool {
    use std::io::Read;
    if path == "-" {
        return false;
    }
    let mut head = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head == MAGIC
}

fn mcap_err(path: &str, e: impl std::fmt::Display) -> IoError {
    IoError::Csv {
        path: path.to_owned(),
        line: 0,
        message: format!("MCAP: {e}"),
    }
}

/// Reads the IMU (`imu`) or odometer topic of an MCAP file into a [`Log`].
pub(super) fn read_log(path: &str, imu: bool, o: &ReadOptions) -> Result<Log, IoError> {
    let meta = std::fs::metadata(path).map_err(|e| IoError::file(path, e))?;
    if meta.len() > MAX_MCAP_BYTES {
        return Err(IoError::TooLarge {
            path: path.to_owned(),
            what: format!("{} bytes of MCAP (read into memory whole)", meta.len()),
            limit: format!("{MAX_MCAP_BYTES} bytes"),
        });
    }
    let bytes = std::fs::read(path).map_err(|e| IoError::file(path, e))?;
    let (wanted, flag): (&[&str], &str) = if imu {
        (&[IMU_SCHEMA], "--imu-topic")
    } else {
        (&[ODOMETRY_SCHEMA, TWIST_SCHEMA], "--odo-topic")
    };
    let asked = if imu { &o.imu_topic } else { &o.odo_topic };
    let topic = choose_topic(path, &bytes, wanted, asked.as_deref(), flag)?;
    let (kind, names) = if imu {
        (
            Kind::Imu(ImuKind::Rates),
            [
                "header.stamp",
                "angular_velocity.x",
                "angular_velocity.y",
                "angular_velocity.z",
                "linear_acceleration.x",
                "linear_acceleration.y",
                "linear_acceleration.z",
            ],
        )
    } else {
        (
            Kind::Odo(OdoKind::Speed),
            ["header.stamp", "twist.linear.x", "", "", "", "", ""],
        )
    };
    let names = names
        .iter()
        .filter(|n| !n.is_empty())
        .map(|n| format!("{topic}: {n}"))
        .collect();
    let mut b = LogBuilder::new(path, kind, names);
    let mut index = 0u64;
    for m in mcap::MessageStream::new(&bytes).map_err(|e| mcap_err(path, e))? {
        let m = m.map_err(|e| mcap_err(path, e))?;
        if m.channel.topic != topic {
            continue;
        }
        index += 1;
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let bad = |why: &str| IoError::Csv {
            path: path.to_owned(),
            line: index,
            message: format!("MCAP message {index} of `{topic}` ({schema}): {why}"),
        };
        if m.channel.message_encoding != "cdr" {
            return Err(bad(&format!(
                "message encoding `{}`, expected `cdr` (ROS 2)",
                m.channel.message_encoding
            )));
        }
        let msg = decode(&m.data, schema).ok_or_else(|| bad("too short for its type"))?;
        let row = if imu {
            let axes = o.axes.unwrap_or(ImuAxes::FLU);
            let g = axes.to_rfu([msg[1], msg[2], msg[3]]);
            let a = axes.to_rfu([msg[4], msg[5], msg[6]]);
            [msg[0], index as f64, g[0], g[1], g[2], a[0], a[1], a[2]]
        } else {
            [
                msg[0] - o.odo_delay_s,
                index as f64,
                msg[1],
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ]
        };
        b.push(row)?;
    }
    b.finish(imu)
}

/// The topic to read: the one asked for (which must exist with a wanted type), or
/// the only topic of a wanted type.
fn choose_topic(
    path: &str,
    bytes: &[u8],
    wanted: &[&str],
    asked: Option<&str>,
    flag: &str,
) -> Result<String, IoError> {
    let summary = mcap::Summary::read(bytes).map_err(|e| mcap_err(path, e))?;
    let mut topics = BTreeMap::new();
    if let Some(s) = summary {
        for c in s.channels.values() {
            let schema = c.schema.as_ref().map_or("", |s| s.name.as_str());
            topics.insert(c.topic.clone(), schema.to_owned());
        }
    } else {
        // No summary section (a log cut short): find the channels by reading.
        for m in mcap::MessageStream::new(bytes).map_err(|e| mcap_err(path, e))? {
            let m = m.map_err(|e| mcap_err(path, e))?;
            let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            topics
                .entry(m.channel.topic.clone())
                .or_insert_with(|| schema.to_owned());
        }
    }
    let list = || {
        topics
            .iter()
            .map(|(t, s)| format!("{t} ({s})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let bad = |message: String| IoError::BadOption {
        name: format!("{path}: {flag}"),
        message,
    };
    match asked {
        Some(t) => match topics.get(t) {
            Some(s) if wanted.contains(&s.as_str()) => Ok(t.to_owned()),
            Some(s) => Err(bad(format!(
                "topic `{t}` holds {s}, expected {}",
                wanted.join(" or ")
            ))),
            None => Err(bad(format!("no topic `{t}`; the file has: {}", list()))),
        },
        None => {
            let fit: Vec<&String> = topics
                .iter()
                .filter(|(_, s)| wanted.contains(&s.as_str()))
                .map(|(t, _)| t)
                .collect();
            match fit.as_slice() {
                [one] => Ok((*one).clone()),
                [] => Err(bad(format!(
                    "no topic of type {}; the file has: {}",
                    wanted.join(" or "),
                    list()
                ))),
                _ => Err(bad(format!(
                    "several topics of type {}: {}; name one",
                    wanted.join(" or "),
                    fit.iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))),
            }
        }
    }
}

/// A CDR reader: alignment is counted from the end of the 4-byte encapsulation header.
struct Cdr<'a> {
    b: &'a [u8],
    pos: usize,
    le: bool,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Option<Self> {
        let le = match data.get(..2)? {
            [0, 1] | [0, 3] => true,
            [0, 0] | [0, 2] => false,
            _ => return None,
        };
        Some(Self {
            b: data.get(4..)?,
            pos: 0,
            le,
        })
    }

    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        self.pos = self.pos.next_multiple_of(N);
        let s = self.b.get(self.pos..self.pos + N)?;
        self.pos += N;
        s.try_into().ok()
    }

    fn u32(&mut self) -> Option<u32> {
        let b = self.take::<4>()?;
        Some(if self.le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn f64(&mut self) -> Option<f64> {
        let b = self.take::<8>()?;
        Some(if self.le {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    fn skip_f64(&mut self, n: usize) -> Option<()> {
        for _ in 0..n {
            self.f64()?;
        }
        Some(())
    }

    fn skip_string(&mut self) -> Option<()> {
        let n = self.u32()? as usize;
        self.pos = self.pos.checked_add(n).filter(|&e| e <= self.b.len())?;
        Some(())
    }

    /// `std_msgs/Header`: the stamp in seconds.
    fn header(&mut self) -> Option<f64> {
        let sec = self.u32()? as i32;
        let nanosec = self.u32()?;
        self.skip_string()?;
        Some(stamp_s(sec, nanosec))
    }

    fn vec3(&mut self) -> Option<[f64; 3]> {
        Some([self.f64()?, self.f64()?, self.f64()?])
    }
}

/// A ROS time in seconds (as `odoins` reads it, and as a CSV of the same drive holds it).
pub fn stamp_s(sec: i32, nanosec: u32) -> f64 {
    f64::from(sec) + f64::from(nanosec) * 1e-9
}

/// `[t, ω xyz, f xyz]` of an Imu, `[t, speed]` of an Odometry or TwistStamped.
fn decode(data: &[u8], schema: &str) -> Option<[f64; 7]> {
    let mut c = Cdr::new(data)?;
    let t = c.header()?;
    match schema {
        IMU_SCHEMA => {
            c.skip_f64(4 + 9)?;
            let w = c.vec3()?;
            c.skip_f64(9)?;
            let f = c.vec3()?;
            Some([t, w[0], w[1], w[2], f[0], f[1], f[2]])
        }
        ODOMETRY_SCHEMA => {
            c.skip_string()?;
            c.skip_f64(3 + 4 + 36)?;
            let v = c.vec3()?;
            Some([t, v[0], 0.0, 0.0, 0.0, 0.0, 0.0])
        }
        TWIST_SCHEMA => {
            let v = c.vec3()?;
            Some([t, v[0], 0.0, 0.0, 0.0, 0.0, 0.0])
        }
        _ => None,
    }
}

/// A CDR writer (little-endian), the inverse of [`Cdr`].
struct CdrOut(Vec<u8>);

impl CdrOut {
    fn new() -> Self {
        Self(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.align(8);
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn header(&mut self, (sec, nanosec): (i32, u32), frame: &str) {
        self.u32(sec as u32);
        self.u32(nanosec);
        self.string(frame);
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
}

/// One message of [`write_ros2_log`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RosMessage {
    /// `sensor_msgs/msg/Imu` on `/imu`: stamp, angular velocity (rad/s), linear
    /// acceleration (m/s²), both in the IMU's (forward-left-up) frame.
    Imu {
        /// `header.stamp` (sec, nanosec).
        stamp: (i32, u32),
        /// rad/s.
        gyro_radps: [f64; 3],
        /// m/s².
        accel_mps2: [f64; 3],
    },
    /// `nav_msgs/msg/Odometry` on `/odom`: stamp and forward speed (m/s).
    Odometry {
        /// `header.stamp` (sec, nanosec).
        stamp: (i32, u32),
        /// `twist.twist.linear.x` (m/s).
        speed_mps: f64,
    },
    /// `geometry_msgs/msg/TwistStamped` on `/twist`: stamp and forward speed (m/s).
    Twist {
        /// `header.stamp` (sec, nanosec).
        stamp: (i32, u32),
        /// `twist.linear.x` (m/s).
        speed_mps: f64,
    },
}

/// Writes a ROS 2 log as MCAP (CDR messages on `/imu`, `/odom`, `/twist`), e.g. a
/// simulated drive to try the ROS 2 input with.
pub fn write_ros2_log(path: &std::path::Path, messages: &[RosMessage]) -> Result<(), IoError> {
    let name = path.display().to_string();
    let err = |e: mcap::McapError| mcap_err(&name, e);
    let file = std::fs::File::create(path).map_err(|e| IoError::file(&name, e))?;
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).map_err(err)?;
    // Only the topics that have messages, so that a reader finds one of each type.
    let mut channels = BTreeMap::new();
    for m in messages {
        let (topic, schema) = match m {
            RosMessage::Imu { .. } => ("/imu", IMU_SCHEMA),
            RosMessage::Odometry { .. } => ("/odom", ODOMETRY_SCHEMA),
            RosMessage::Twist { .. } => ("/twist", TWIST_SCHEMA),
        };
        if !channels.contains_key(topic) {
            let s = w.add_schema(schema, "ros2msg", b"").map_err(err)?;
            let c = w
                .add_channel(s, topic, "cdr", &BTreeMap::new())
                .map_err(err)?;
            channels.insert(topic, c);
        }
    }
    for (seq, m) in messages.iter().enumerate() {
        let mut c = CdrOut::new();
        let (topic, stamp) = match *m {
            RosMessage::Imu {
                stamp,
                gyro_radps,
                accel_mps2,
            } => {
                c.header(stamp, "imu_link");
                let mut covariance = [0.0; 9];
                covariance[0] = -1.0; // orientation not given (REP 145)
                c.f64s(&[0.0, 0.0, 0.0, 1.0]);
                c.f64s(&covariance);
                c.f64s(&gyro_radps);
                c.f64s(&[0.0; 9]);
                c.f64s(&accel_mps2);
                c.f64s(&[0.0; 9]);
                ("/imu", stamp)
            }
            RosMessage::Odometry { stamp, speed_mps } => {
                c.header(stamp, "odom");
                c.string("base_link");
                c.f64s(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
                c.f64s(&[0.0; 36]);
                c.f64s(&[speed_mps, 0.0, 0.0, 0.0, 0.0, 0.0]);
                c.f64s(&[0.0; 36]);
                ("/odom", stamp)
            }
            RosMessage::Twist { stamp, speed_mps } => {
                c.header(stamp, "base_link");
                c.f64s(&[speed_mps, 0.0, 0.0, 0.0, 0.0, 0.0]);
                ("/twist", stamp)
            }
        };
        let ns =
            u64::try_from(i64::from(stamp.0) * 1_000_000_000 + i64::from(stamp.1)).unwrap_or(0);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channels[topic],
                sequence: seq as u32,
                log_time: ns,
                publish_time: ns,
            },
            &c.0,
        )
        .map_err(err)?;
    }
    w.finish().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_messages_decode_to_what_was_written() {
        let mut c = CdrOut::new();
        c.header((12, 500_000_000), "imu_link");
        c.f64s(&[0.0, 0.0, 0.0, 1.0]);
        c.f64s(&[0.0; 9]);
        c.f64s(&[0.1, -0.2, 0.3]);
        c.f64s(&[0.0; 9]);
        c.f64s(&[1.0, 2.0, 9.8]);
        c.f64s(&[0.0; 9]);
        assert_eq!(
            decode(&c.0, IMU_SCHEMA),
            Some([12.5, 0.1, -0.2, 0.3, 1.0, 2.0, 9.8])
        );
        assert_eq!(decode(&c.0[..40], IMU_SCHEMA), None, "cut short");
        let mut t = CdrOut::new();
        t.header((3, 0), "base_link");
        t.f64s(&[4.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            decode(&t.0, TWIST_SCHEMA).map(|m| m[..2].to_vec()),
            Some(vec![3.0, 4.5])
        );
    }
}
