//! Several reward servers behind one client: every scene is routed to one server by
//! rendezvous (highest-random-weight) hashing of the scene id over the current endpoints, so
//! each scene's cost bank lives on one server, and when an endpoint appears or disappears
//! only the scenes it gains or held move. A scene that moves starts with the new server's
//! bank for it (empty, or restored from that server's snapshot).
//!
//! Addresses: `shm://NAME` and `http(s)://host:port` (or bare `host:port`) are one endpoint
//! each; `dns://host:port` (also `dns:///host:port`) is every address `host` resolves to, and
//! is resolved again by [`RewardPool::refresh`] — what a headless Kubernetes Service needs,
//! whose DNS name lists the ready pods.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use foundobj_security::ClientSecurity;

use crate::client::RewardClient;
use crate::error::{Error, Result};

/// One parsed address.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Spec {
    /// One endpoint, as given.
    Fixed(String),
    /// Every address of `host`, with `port`.
    Dns { host: String, port: u16 },
}

fn parse(address: &str) -> Result<Spec> {
    let Some(rest) = address.strip_prefix("dns://") else {
        return Ok(Spec::Fixed(address.to_string()));
    };
    let rest = rest.trim_start_matches('/');
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| Error::invalid(format!("{address:?}: expected dns://HOST:PORT")))?;
    let port = port
        .parse()
        .map_err(|_| Error::invalid(format!("{address:?}: bad port {port:?}")))?;
    if host.is_empty() {
        return Err(Error::invalid(format!("{address:?}: empty host")));
    }
    Ok(Spec::Dns {
        host: host.to_string(),
        port,
    })
}

/// The rendezvous weight of `endpoint` for `scene` (xxh3; the same in every process).
fn weight(endpoint: &str, scene: &str) -> u64 {
    let mut key = Vec::with_capacity(endpoint.len() + scene.len() + 1);
    key.extend_from_slice(endpoint.as_bytes());
    key.push(0);
    key.extend_from_slice(scene.as_bytes());
    xxhash_rust::xxh3::xxh3_64(&key)
}

/// Index of the endpoint (by key) that owns `scene`; `None` when there is none.
pub fn owner<'a>(endpoints: impl IntoIterator<Item = &'a str>, scene: &str) -> Option<usize> {
    endpoints
        .into_iter()
        .enumerate()
        .max_by_key(|(_, e)| (weight(e, scene), *e))
        .map(|(i, _)| i)
}

/// A connected endpoint.
#[derive(Debug, Clone)]
struct Endpoint {
    key: String,
    client: RewardClient,
}

/// Clients of every reward server of a run, routed by scene.
#[derive(Debug)]
pub struct RewardPool {
    specs: Vec<Spec>,
    endpoints: Mutex<Vec<Endpoint>>,
    timeout: Duration,
    max_message_bytes: usize,
    security: ClientSecurity,
}

impl RewardPool {
    /// Resolves and connects `addresses`; endpoints that cannot be reached are left out (and
    /// tried again on refresh), but at least one must answer.
    pub async fn connect(
        addresses: &[String],
        timeout: Duration,
        max_message_bytes: usize,
        security: &ClientSecurity,
    ) -> Result<Arc<Self>> {
        if addresses.is_empty() {
            return Err(Error::invalid("no reward server address"));
        }
        let pool = Arc::new(RewardPool {
            specs: addresses.iter().map(|a| parse(a)).collect::<Result<_>>()?,
            endpoints: Mutex::new(Vec::new()),
            timeout,
            max_message_bytes,
            security: security.clone(),
        });
        pool.refresh().await?;
        Ok(pool)
    }

    /// Every endpoint the addresses name now.
    async fn resolve(&self) -> Vec<String> {
        let mut keys = Vec::new();
        for spec in &self.specs {
            match spec {
                Spec::Fixed(a) => keys.push(a.clone()),
                Spec::Dns { host, port } => match tokio::net::lookup_host((host.as_str(), *port))
                    .await
                {
                    Ok(addrs) => keys.extend(addrs.map(|a| format!("http://{a}"))),
                    Err(e) => tracing::warn!(host, error = %e, "reward servers: DNS lookup failed"),
                },
            }
        }
        keys.sort();
        keys.dedup();
        keys
    }

    /// Resolves the addresses again, connects new endpoints and drops vanished ones; errors
    /// when no endpoint is left.
    pub async fn refresh(&self) -> Result<()> {
        let keys = self.resolve().await;
        let known: Vec<Endpoint> = self.lock().clone();
        let mut next = Vec::with_capacity(keys.len());
        for key in keys {
            if let Some(e) = known.iter().find(|e| e.key == key) {
                next.push(e.clone());
                continue;
            }
            match RewardClient::connect(&key, self.timeout, self.max_message_bytes, &self.security)
                .await
            {
                Ok(client) => {
                    tracing::info!(endpoint = %key, "reward server added");
                    next.push(Endpoint { key, client });
                }
                Err(e) => tracing::warn!(endpoint = %key, error = %e, "reward server unreachable"),
            }
        }
        for gone in known
            .iter()
            .filter(|e| !next.iter().any(|n| n.key == e.key))
        {
            tracing::info!(endpoint = %gone.key, "reward server removed");
        }
        let empty = next.is_empty();
        *self.lock() = next;
        if empty {
            return Err(Error::Unavailable(
                "no reward server answers at any of the given addresses".into(),
            ));
        }
        Ok(())
    }

    /// Refreshes every `every` in the background (when any address is a `dns://` one).
    pub fn spawn_refresh(self: &Arc<Self>, every: Duration) {
        if !self.specs.iter().any(|s| matches!(s, Spec::Dns { .. })) {
            return;
        }
        let pool = Arc::downgrade(self);
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(every).await;
                let Some(pool) = pool.upgrade() else { return };
                if let Err(e) = pool.refresh().await {
                    tracing::warn!(error = %e, "reward servers: refresh");
                }
            }
        });
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Endpoint>> {
        self.endpoints.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The endpoint that owns `scene` and a client of it.
    pub fn route(&self, scene: &str) -> Result<(String, RewardClient)> {
        let endpoints = self.lock();
        let i = owner(endpoints.iter().map(|e| e.key.as_str()), scene)
            .ok_or_else(|| Error::Unavailable("no reward server connected".into()))?;
        Ok((endpoints[i].key.clone(), endpoints[i].client.clone()))
    }

    /// The connected endpoints.
    pub fn endpoints(&self) -> Vec<String> {
        self.lock().iter().map(|e| e.key.clone()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse() {
        assert_eq!(parse("shm://x").unwrap(), Spec::Fixed("shm://x".into()));
        assert_eq!(
            parse("dns:///reward-server:50051").unwrap(),
            Spec::Dns {
                host: "reward-server".into(),
                port: 50051
            }
        );
        assert!(parse("dns://nohost").is_err());
        assert!(parse("dns://:1").is_err());
        assert!(parse("dns://h:x").is_err());
    }

    #[test]
    fn rendezvous_moves_only_the_scenes_of_a_changed_endpoint() {
        let all = [
            "http://10.0.0.1:1",
            "http://10.0.0.2:1",
            "http://10.0.0.3:1",
        ];
        let scenes: Vec<String> = (0..600).map(|i| format!("scene{i:04}_00")).collect();
        let owners: Vec<usize> = scenes
            .iter()
            .map(|s| owner(all.iter().copied(), s).unwrap())
            .collect();
        // Balanced within a few percent, and stable.
        for e in 0..3 {
            let n = owners.iter().filter(|&&o| o == e).count();
            assert!((150..250).contains(&n), "endpoint {e} owns {n} of 600");
        }
        assert_eq!(owners[7], owner(all.iter().copied(), &scenes[7]).unwrap());
        // Remove endpoint 1: only its scenes move.
        let two = [all[0], all[2]];
        for (s, &o) in scenes.iter().zip(&owners) {
            let now = two[owner(two.iter().copied(), s).unwrap()];
            if o != 1 {
                assert_eq!(now, all[o], "{s} moved although its server stayed");
            }
        }
        // Order of the endpoint list does not matter.
        let shuffled = [all[2], all[0], all[1]];
        for s in &scenes {
            assert_eq!(
                shuffled[owner(shuffled.iter().copied(), s).unwrap()],
                all[owner(all.iter().copied(), s).unwrap()]
            );
        }
        assert_eq!(owner(std::iter::empty(), "s"), None);
    }
}
