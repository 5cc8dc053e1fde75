//! The boundary of aware: every message that crosses a process boundary ([`messages`]), the
//! service names ([`services`]), the one codec that turns messages into bytes ([`codec`]), and
//! the JSON Lines session log that labs exchange ([`log`]), every message's named form for a person to read ([`named`]), the population prior file ([`prior`]), and the reading of text files
//! ([`text`]: a byte that is not UTF-8 is named by its line).
//!
//! Architecture invariant: if a type is serialised anywhere in aware, it is defined here.

pub mod codec;
pub mod log;
pub mod messages;
pub mod named;
pub mod prior;
pub mod services;
pub mod text;
