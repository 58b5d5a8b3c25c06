//! Where a slave listens, as the command line says it: `udp:ADDR:PORT`
//! (XCP on Ethernet over UDP) or `can:IFACE` (XCP on CAN).
use std::fmt;
use std::net::{SocketAddr, ToSocketAddrs};
use std::str::FromStr;

/// A slave's endpoint.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Endpoint {
    /// UDP on this address (port 0: any free port).
    Udp(SocketAddr),
    /// CAN on this interface (the ids come from the link file).
    Can(String),
}

/// A malformed endpoint.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("XCP endpoint {text:?}: {why}; expected udp:ADDR:PORT (e.g. udp:127.0.0.1:5555) or can:IFACE (e.g. can:vcan0)")]
pub struct EndpointError {
    /// What was given.
    pub text: String,
    /// What is wrong with it.
    pub why: String,
}

impl FromStr for Endpoint {
    type Err = EndpointError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |why: &str| EndpointError {
            text: s.into(),
            why: why.into(),
        };
        if let Some(rest) = s.strip_prefix("udp:") {
            let addr = rest
                .to_socket_addrs()
                .map_err(|e| err(&format!("{rest:?} is no address and port ({e})")))?
                .find(|a| a.is_ipv4())
                .ok_or_else(|| err("no IPv4 address"))?;
            return Ok(Endpoint::Udp(addr));
        }
        if let Some(iface) = s.strip_prefix("can:") {
            if iface.is_empty() || iface.len() > 15 {
                return Err(err("a CAN interface name has 1 to 15 characters"));
            }
            return Ok(Endpoint::Can(iface.into()));
        }
        Err(err("unknown transport"))
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Udp(a) => write!(f, "udp:{a}"),
            Endpoint::Can(i) => write!(f, "can:{i}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_parse_and_print_back() {
        let u: Endpoint = "udp:127.0.0.1:5555".parse().unwrap();
        assert_eq!(u, Endpoint::Udp("127.0.0.1:5555".parse().unwrap()));
        assert_eq!(u.to_string(), "udp:127.0.0.1:5555");
        assert_eq!(
            "can:vcan0".parse::<Endpoint>().unwrap(),
            Endpoint::Can("vcan0".into())
        );
        for bad in [
            "tcp:1.2.3.4:5",
            "udp:1.2.3.4",
            "udp:",
            "can:",
            "can:abcdefghijklmnop",
        ] {
            let e = bad.parse::<Endpoint>().unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("udp:ADDR:PORT"), "{e}");
        }
    }
}
