//! Recordings of an aware graph: the MCAP file format as aware writes and reads it ([`file`]),
//! the recorder process that subscribes to every topic and writes one file ([`record`]), and
//! the player process that publishes a recording's topics in place of the processes that made
//! them ([`play`]).
//!
//! A recording is one MCAP file: zstd-compressed chunks with message indexes and a summary;
//! one channel per service, named as the service; the schema name is the message type name
//! with its version (`aware.TaskEvent.v1`), the schema is the message's JSON Schema, and the
//! message bytes are the one codec's (`aware_interfaces::codec`, bincode), which the channel's
//! metadata names. Log time is when the recorder received the message (ns since the Unix
//! epoch), publish time the message's experiment time. Metadata records say how the recording
//! was made (the command, the experiment, the launch file and every process's configuration).

pub mod episodes;
pub mod file;
pub mod lenient;
pub mod play;
pub mod ports;
pub mod record;
pub mod report;
