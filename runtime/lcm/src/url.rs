//! LCM URLs, `provider://network?key=value&...`, parsed the way the LCM libraries read them.
//!
//! Unlike the C library, which prints a warning and carries on, an unknown option or a bad value is an
//! error that names it: a typo in `recv_buf_size` should not silently drop every large frame.

use std::net::Ipv4Addr;
use std::path::PathBuf;

/// The URL LCM uses when none is given and `LCM_DEFAULT_URL` is unset.
pub const DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0";
/// The environment variable LCM reads when the URL is empty.
pub const DEFAULT_URL_ENV: &str = "LCM_DEFAULT_URL";
/// LCM's default multicast group.
pub const DEFAULT_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 76, 67);
/// LCM's default multicast port.
pub const DEFAULT_PORT: u16 = 7667;

/// A parsed LCM URL: which provider, and its options.
#[derive(Debug, Clone, PartialEq)]
pub enum LcmUrl {
    /// `udpm://group:port?ttl=N&recv_buf_size=BYTES`
    Udpm(UdpmUrl),
    /// `file:///path?mode=r|w|a&speed=S&start_timestamp=US`
    File(FileUrl),
    /// `memq://`: in-process only.
    Memq,
}

/// Options of the UDP multicast provider.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UdpmUrl {
    /// Multicast group (224.0.0.0/4).
    pub group: Ipv4Addr,
    /// UDP port shared by every peer of the group.
    pub port: u16,
    /// IP_MULTICAST_TTL: 0 keeps traffic on this host, 1 on the local network.
    pub ttl: u8,
    /// Requested kernel receive buffer (SO_RCVBUF); `None` keeps the kernel default.
    pub recv_buf_size_bytes: Option<usize>,
}

impl Default for UdpmUrl {
    fn default() -> Self {
        Self {
            group: DEFAULT_GROUP,
            port: DEFAULT_PORT,
            ttl: 0,
            recv_buf_size_bytes: None,
        }
    }
}

/// What the file provider does with its log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileMode {
    /// Replay the log to subscribers (`mode=r`, the default).
    Read,
    /// Truncate and write every published message (`mode=w`).
    Write,
    /// Append every published message (`mode=a`).
    Append,
}

/// Options of the event-log provider.
#[derive(Debug, Clone, PartialEq)]
pub struct FileUrl {
    /// The log file.
    pub path: PathBuf,
    /// Read, write or append.
    pub mode: FileMode,
    /// Replay speed relative to the recorded time; 0 means as fast as the subscribers take them.
    pub speed: f64,
    /// Skip events recorded before this time (µs since the epoch, as in the log).
    pub start_timestamp_us: Option<i64>,
}

/// Why an LCM URL could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UrlError {
    /// No `://` separating the provider from the rest.
    #[error("LCM URL {url:?} has no provider: expected provider://network?options, e.g. {DEFAULT_URL}")]
    MissingProvider { url: String },
    /// A provider other than udpm, file and memq.
    #[error("LCM URL {url:?} names unknown provider {provider:?}: expected udpm, file or memq")]
    UnknownProvider { url: String, provider: String },
    /// The udpm network part is not `a.b.c.d[:port]` with a multicast address.
    #[error("bad udpm network {network:?}: {reason}")]
    BadNetwork { network: String, reason: &'static str },
    /// The file provider was given no path.
    #[error("file URL {url:?} has no path: expected file:///path/to/log")]
    MissingPath { url: String },
    /// An option the provider does not know.
    #[error("unknown option {key:?} for the {provider} provider: expected one of {allowed}")]
    UnknownOption {
        provider: &'static str,
        key: String,
        allowed: &'static str,
    },
    /// An option given twice.
    #[error("option {key:?} given twice")]
    DuplicateOption { key: String },
    /// An option whose value does not parse or is out of range.
    #[error("bad value {value:?} for option {key:?}: expected {expected}")]
    BadValue {
        key: String,
        value: String,
        expected: &'static str,
    },
}

/// The URL LCM would use for `url`: itself, or `LCM_DEFAULT_URL` when empty, or [`DEFAULT_URL`].
pub fn resolve(url: &str) -> String {
    resolve_with(url, std::env::var(DEFAULT_URL_ENV).ok().as_deref())
}

/// [`resolve`] with the environment's value passed in.
pub fn resolve_with(url: &str, default_url_env: Option<&str>) -> String {
    match (url, default_url_env) {
        ("", Some(from_env)) if !from_env.is_empty() => from_env.to_owned(),
        ("", _) => DEFAULT_URL.to_owned(),
        (url, _) => url.to_owned(),
    }
}

impl LcmUrl {
    /// Parses `url`; an empty string means `LCM_DEFAULT_URL`, then [`DEFAULT_URL`], as in LCM.
    pub fn parse(url: &str) -> Result<Self, UrlError> {
        let url = resolve(url);
        let (provider, rest) = url
            .split_once("://")
            .ok_or_else(|| UrlError::MissingProvider { url: url.clone() })?;
        let (network, query) = rest.split_once('?').unwrap_or((rest, ""));
        let options = parse_options(query)?;
        match provider {
            "udpm" => parse_udpm(network, &options).map(LcmUrl::Udpm),
            "file" => parse_file(&url, network, &options).map(LcmUrl::File),
            "memq" => {
                reject_unknown("memq", &options, &[], "no options")?;
                Ok(LcmUrl::Memq)
            }
            other => Err(UrlError::UnknownProvider {
                url: url.clone(),
                provider: other.to_owned(),
            }),
        }
    }
}

fn parse_options(query: &str) -> Result<Vec<(String, String)>, UrlError> {
    let mut options: Vec<(String, String)> = Vec::new();
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').ok_or_else(|| UrlError::BadValue {
            key: pair.to_owned(),
            value: String::new(),
            expected: "key=value",
        })?;
        if options.iter().any(|(k, _)| k == key) {
            return Err(UrlError::DuplicateOption { key: key.to_owned() });
        }
        options.push((key.to_owned(), value.to_owned()));
    }
    Ok(options)
}

fn reject_unknown(
    provider: &'static str,
    options: &[(String, String)],
    known: &[&str],
    allowed: &'static str,
) -> Result<(), UrlError> {
    match options.iter().find(|(k, _)| !known.contains(&k.as_str())) {
        Some((key, _)) => Err(UrlError::UnknownOption {
            provider,
            key: key.clone(),
            allowed,
        }),
        None => Ok(()),
    }
}

fn option<'a>(options: &'a [(String, String)], key: &str) -> Option<&'a str> {
    options.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

fn bad(key: &str, value: &str, expected: &'static str) -> UrlError {
    UrlError::BadValue {
        key: key.to_owned(),
        value: value.to_owned(),
        expected,
    }
}

fn parse_udpm(network: &str, options: &[(String, String)]) -> Result<UdpmUrl, UrlError> {
    reject_unknown(
        "udpm",
        options,
        &["ttl", "recv_buf_size", "transmit_only"],
        "ttl, recv_buf_size",
    )?;
    let mut url = UdpmUrl::default();
    if !network.is_empty() {
        let (addr, port) = match network.split_once(':') {
            Some((addr, port)) => (addr, Some(port)),
            None => (network, None),
        };
        url.group = addr.parse().map_err(|_| UrlError::BadNetwork {
            network: network.to_owned(),
            reason: "the address is not a dotted IPv4 address",
        })?;
        if !url.group.is_multicast() {
            return Err(UrlError::BadNetwork {
                network: network.to_owned(),
                reason: "the address is not a multicast group (224.0.0.0/4)",
            });
        }
        if let Some(port) = port {
            url.port = port.parse().map_err(|_| UrlError::BadNetwork {
                network: network.to_owned(),
                reason: "the port is not an integer in 0..=65535",
            })?;
        }
    }
    if let Some(ttl) = option(options, "ttl") {
        url.ttl = ttl
            .parse()
            .map_err(|_| bad("ttl", ttl, "an integer in 0..=255"))?;
    }
    if let Some(size) = option(options, "recv_buf_size") {
        let bytes: usize = size
            .parse()
            .map_err(|_| bad("recv_buf_size", size, "a byte count"))?;
        if bytes == 0 || bytes > i32::MAX as usize {
            return Err(bad("recv_buf_size", size, "a byte count in 1..=2147483647"));
        }
        url.recv_buf_size_bytes = Some(bytes);
    }
    // `transmit_only` is accepted and ignored, as the C library has done since it became obsolete.
    Ok(url)
}

fn parse_file(url: &str, network: &str, options: &[(String, String)]) -> Result<FileUrl, UrlError> {
    reject_unknown(
        "file",
        options,
        &["mode", "speed", "start_timestamp"],
        "mode, speed, start_timestamp",
    )?;
    if network.is_empty() {
        return Err(UrlError::MissingPath { url: url.to_owned() });
    }
    let mode = match option(options, "mode") {
        None | Some("r") => FileMode::Read,
        Some("w") => FileMode::Write,
        Some("a") => FileMode::Append,
        Some(other) => return Err(bad("mode", other, "r, w or a")),
    };
    let speed = match option(options, "speed") {
        None => 1.0,
        Some(s) => match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => v,
            _ => return Err(bad("speed", s, "a finite number >= 0 (0 = as fast as possible)")),
        },
    };
    let start_timestamp_us = match option(options, "start_timestamp") {
        None => None,
        Some(s) => Some(
            s.parse()
                .map_err(|_| bad("start_timestamp", s, "an integer in µs"))?,
        ),
    };
    Ok(FileUrl {
        path: PathBuf::from(network),
        mode,
        speed,
        start_timestamp_us,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;

    #[test]
    fn default_url_is_lcm_default() {
        let url = LcmUrl::parse(DEFAULT_URL).unwrap();
        assert_eq!(url, LcmUrl::Udpm(UdpmUrl::default()));
    }

    #[test]
    fn udpm_options_parse() {
        let url = LcmUrl::parse("udpm://239.255.76.68:7700?ttl=1&recv_buf_size=8388608").unwrap();
        assert_eq!(
            url,
            LcmUrl::Udpm(UdpmUrl {
                group: Ipv4Addr::new(239, 255, 76, 68),
                port: 7700,
                ttl: 1,
                recv_buf_size_bytes: Some(8_388_608)
            })
        );
        assert_eq!(
            LcmUrl::parse("udpm://").unwrap(),
            LcmUrl::Udpm(UdpmUrl::default())
        );
        let no_port = LcmUrl::parse("udpm://239.1.2.3").unwrap();
        assert_eq!(
            no_port,
            LcmUrl::Udpm(UdpmUrl {
                group: Ipv4Addr::new(239, 1, 2, 3),
                ..UdpmUrl::default()
            })
        );
    }

    #[test]
    fn unknown_option_is_named() {
        let err = LcmUrl::parse("udpm://239.255.76.67:7667?recv_buf=1").unwrap_err();
        assert!(
            matches!(&err, UrlError::UnknownOption { key, .. } if key == "recv_buf"),
            "{err}"
        );
        assert!(err.to_string().contains("recv_buf"));
    }

    #[test]
    fn bad_values_are_errors() {
        assert!(matches!(
            LcmUrl::parse("udpm://?ttl=300"),
            Err(UrlError::BadValue { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("udpm://?recv_buf_size=-1"),
            Err(UrlError::BadValue { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("udpm://10.0.0.1:7667"),
            Err(UrlError::BadNetwork { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("udpm://239.1.1.1:99999"),
            Err(UrlError::BadNetwork { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("tcpq://x"),
            Err(UrlError::UnknownProvider { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("239.255.76.67"),
            Err(UrlError::MissingProvider { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("udpm://?ttl=0&ttl=1"),
            Err(UrlError::DuplicateOption { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("file:///x?mode=rw"),
            Err(UrlError::BadValue { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("file:///x?speed=-1"),
            Err(UrlError::BadValue { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("file://?mode=r"),
            Err(UrlError::MissingPath { .. })
        ));
        assert!(matches!(
            LcmUrl::parse("memq://?a=b"),
            Err(UrlError::UnknownOption { .. })
        ));
    }

    #[test]
    fn file_url_parses() {
        let url = LcmUrl::parse("file:///tmp/a.lcmlog?mode=w&speed=0&start_timestamp=12").unwrap();
        assert_eq!(
            url,
            LcmUrl::File(FileUrl {
                path: PathBuf::from("/tmp/a.lcmlog"),
                mode: FileMode::Write,
                speed: 0.0,
                start_timestamp_us: Some(12)
            })
        );
        let read = LcmUrl::parse("file://rel.log").unwrap();
        assert!(matches!(read, LcmUrl::File(FileUrl { mode: FileMode::Read, speed, .. }) if speed == 1.0));
    }

    #[test]
    fn empty_url_takes_environment_then_default() {
        assert_eq!(resolve_with("", Some("memq://")), "memq://");
        assert_eq!(resolve_with("", Some("")), DEFAULT_URL);
        assert_eq!(resolve_with("", None), DEFAULT_URL);
        assert_eq!(resolve_with("file:///a", Some("memq://")), "file:///a");
    }
}
