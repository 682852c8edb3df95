//! The client side of the reward service over shared memory: the same prost-encoded
//! RewardService calls as gRPC, carried by [`foundobj_shm`] as service [`SERVICE`] of
//! `shm://NAME` (the reward server's `shm` module answers them).

use std::time::Duration;

use foundobj_proto::v1 as pb;
use pb::reward_reply::Result as Reply;
use prost::Message;

pub use foundobj_shm::parse_address;

use crate::error::{Error, Result};

/// The service name of the reward service under `shm://NAME`.
pub const SERVICE: &str = "reward";

/// A blocking client of the reward service at `shm://NAME` (one call at a time; make one
/// per thread).
#[derive(Debug)]
pub struct ShmClient {
    inner: foundobj_shm::ShmClient,
    timeout: Duration,
}

impl ShmClient {
    /// Connects to a running server at `shm://name`; calls give up after `timeout`.
    pub fn connect(name: &str, timeout: Duration) -> Result<Self> {
        Ok(ShmClient {
            inner: foundobj_shm::ShmClient::connect(name, SERVICE)?,
            timeout,
        })
    }

    /// Sends one call and waits for its answer; a server-side error comes back as the
    /// [`Error`] of its status code.
    pub fn call(&self, request: &pb::RewardRequest) -> Result<Reply> {
        let bytes = self.inner.call(&request.encode_to_vec(), self.timeout)?;
        let reply = pb::RewardReply::decode(bytes.as_slice())
            .map_err(|e| Error::Internal(format!("malformed reply: {e}")))?;
        match reply.result {
            Some(Reply::Error(s)) => Err(Error::from_code(tonic::Code::from(s.code), s.message)),
            Some(r) => Ok(r),
            None => Err(Error::Internal("empty reply".into())),
        }
    }
}
