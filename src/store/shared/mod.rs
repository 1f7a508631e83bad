//! What both backends share: the row shapes a record is stored as and their decoders,
//! the time and JSON codecs, the audit entries each write records, and the rules a write
//! must keep. A backend only persists; what a stored value means is said here, once.

pub(crate) mod audit;
pub(crate) mod codec;
pub(crate) mod rows;
pub(crate) mod rules;
