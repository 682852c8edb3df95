//! Separate network hosts on one machine: Linux network namespaces, each joined to one bridge
//! by a veth link, with addresses `10.R.0.(i+1)/24`. Used to run the processes of a run
//! across real network hops (`foundobj bench rollout --netns`, the multi-host test). Needs
//! root (CAP_NET_ADMIN) and the `ip` tool; everything is removed again on drop.

use std::process::{Command, Stdio};

/// Why a namespace could not be made or changed.
#[derive(Debug, thiserror::Error)]
pub enum NetnsError {
    /// The `ip` tool could not be run.
    #[error("running `ip` (iproute2): {0}")]
    Spawn(#[from] std::io::Error),
    /// `ip` refused (no CAP_NET_ADMIN, a name in use, …).
    #[error("ip {command}: {stderr}")]
    Refused {
        /// The arguments.
        command: String,
        /// What `ip` said.
        stderr: String,
    },
}

/// A set of namespace hosts behind one bridge.
#[derive(Debug)]
pub struct Topology {
    prefix: String,
    hosts: Vec<Host>,
    bridge_ns: String,
}

/// One namespace host.
#[derive(Debug, Clone)]
pub struct Host {
    /// The namespace name.
    pub ns: String,
    /// Its address on the bridge.
    pub ip: String,
    /// Its end of the veth link (inside the namespace).
    pub link: String,
}

fn ip(args: &[&str]) -> Result<(), NetnsError> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()?;
    if !out.status.success() {
        return Err(NetnsError::Refused {
            command: args.join(" "),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    Ok(())
}

impl Topology {
    /// Creates `hosts` namespaces named `{tag}-h{i}` on subnet `10.{subnet}.0.0/24`.
    pub fn create(tag: &str, subnet: u8, hosts: usize) -> Result<Self, NetnsError> {
        let bridge_ns = format!("{tag}-br");
        let mut topology = Topology {
            prefix: tag.to_string(),
            hosts: Vec::new(),
            bridge_ns: bridge_ns.clone(),
        };
        ip(&["netns", "add", &bridge_ns])?;
        let in_bridge = |args: &[&str]| {
            let mut full = vec!["netns", "exec", bridge_ns.as_str(), "ip"];
            full.extend_from_slice(args);
            ip(&full)
        };
        in_bridge(&["link", "add", "br0", "type", "bridge"])?;
        in_bridge(&["link", "set", "br0", "up"])?;
        for i in 0..hosts {
            let ns = format!("{tag}-h{i}");
            ip(&["netns", "add", &ns])?;
            let host = Host {
                ip: format!("10.{subnet}.0.{}", i + 1),
                link: format!("v{i}"),
                ns,
            };
            topology.hosts.push(host.clone());
            let outer = format!("b{i}");
            ip(&[
                "link", "add", &host.link, "netns", &host.ns, "type", "veth", "peer", "name",
                &outer, "netns", &bridge_ns,
            ])?;
            in_bridge(&["link", "set", &outer, "master", "br0"])?;
            in_bridge(&["link", "set", &outer, "up"])?;
            let cidr = format!("{}/24", host.ip);
            for args in [
                vec!["addr", "add", cidr.as_str(), "dev", host.link.as_str()],
                vec!["link", "set", host.link.as_str(), "up"],
                vec!["link", "set", "lo", "up"],
            ] {
                let mut full = vec!["netns", "exec", host.ns.as_str(), "ip"];
                full.extend(args);
                ip(&full)?;
            }
        }
        Ok(topology)
    }

    /// Whether namespaces can be made here (root, `ip` present, CAP_NET_ADMIN).
    pub fn available() -> Result<(), String> {
        let probe = format!("fo-probe-{}", std::process::id());
        ip(&["netns", "add", &probe]).map_err(|e| e.to_string())?;
        let _ = ip(&["netns", "del", &probe]);
        Ok(())
    }

    /// The hosts.
    pub fn hosts(&self) -> &[Host] {
        &self.hosts
    }

    /// A command that runs `program` inside host `i`.
    pub fn command(&self, i: usize, program: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.hosts[i].ns, program]);
        c
    }

    /// Takes host `i`'s link down (`up = false`) or up again.
    pub fn set_link(&self, i: usize, up: bool) -> Result<(), NetnsError> {
        let h = &self.hosts[i];
        ip(&[
            "netns",
            "exec",
            &h.ns,
            "ip",
            "link",
            "set",
            &h.link,
            if up { "up" } else { "down" },
        ])
    }
}

impl Drop for Topology {
    fn drop(&mut self) {
        for h in &self.hosts {
            let _ = ip(&["netns", "del", &h.ns]);
        }
        let _ = ip(&["netns", "del", &self.bridge_ns]);
        tracing::debug!(prefix = %self.prefix, "network namespaces removed");
    }
}
