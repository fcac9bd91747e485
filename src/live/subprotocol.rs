//! The WebSocket subprotocol a viewer asks for, and the one the SDK's server speaks. The SDK
//! accepts only `foxglove.sdk.v1`; Lichtblick, older Foxglove releases and the official npm
//! client (`@foxglove/ws-protocol`) offer only `foxglove.websocket.v1` and are refused with HTTP
//! 400. The two are one protocol under two names (Foxglove's stated position: `foxglove.sdk.v1`
//! is `foxglove.websocket.v1` renamed, the messages byte for byte the same), so the relay
//! (module `relay`) renames it in the handshake: a request that offers only the old name is
//! passed to the SDK offering the new one, and the SDK's answer is passed back naming the old
//! one, so the client sees the protocol it asked for. `Sec-WebSocket-Accept` depends on the
//! key alone, so it stays valid. Pure functions on the handshake's bytes, tested below.

/// The name the SDK's server accepts.
pub const SDK: &str = "foxglove.sdk.v1";
/// The older name of the same protocol.
pub const LEGACY: &str = "foxglove.websocket.v1";
/// The longest HTTP head (request or answer) the relay reads before it gives up on it.
pub const MAX_HEAD_BYTES: usize = 16 * 1024;

/// Where an HTTP head ends (just past its blank line), if it has.
pub fn head_end(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// The request head `head` offered to the SDK: unchanged (`None`) unless it offers the legacy
/// name and not the SDK's, then with its `Sec-WebSocket-Protocol` naming the SDK's.
pub fn offer_to_sdk(head: &[u8]) -> Option<Vec<u8>> {
    let text = std::str::from_utf8(head).ok()?;
    let mut legacy_only = false;
    let mut lines: Vec<String> = Vec::new();
    for line in text.split("\r\n") {
        match protocols(line) {
            Some(offered) if !offered.contains(&SDK) && offered.contains(&LEGACY) => {
                legacy_only = true;
                lines.push(format!("Sec-WebSocket-Protocol: {SDK}"));
            }
            _ => lines.push(line.to_string()),
        }
    }
    legacy_only.then(|| lines.join("\r\n").into_bytes())
}

/// The SDK's answer head `head` as the legacy client expects it: its `Sec-WebSocket-Protocol`
/// naming the legacy protocol.
pub fn answer_legacy(head: &[u8]) -> Vec<u8> {
    let Ok(text) = std::str::from_utf8(head) else { return head.to_vec() };
    let lines: Vec<String> = text
        .split("\r\n")
        .map(|line| match protocols(line) {
            Some(named) if named == [SDK] => format!("Sec-WebSocket-Protocol: {LEGACY}"),
            _ => line.to_string(),
        })
        .collect();
    lines.join("\r\n").into_bytes()
}

/// The protocols a `Sec-WebSocket-Protocol` header line lists (header names are
/// case-insensitive), or `None` for any other line.
fn protocols(line: &str) -> Option<Vec<&str>> {
    let (name, value) = line.split_once(':')?;
    name.trim().eq_ignore_ascii_case("sec-websocket-protocol").then(|| value.split(',').map(str::trim).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEGACY_REQUEST: &[u8] = b"GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
sec-websocket-protocol: foxglove.websocket.v1\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";

    #[test]
    fn a_request_offering_only_the_legacy_name_is_offered_to_the_sdk_by_its_name() {
        let end = head_end(LEGACY_REQUEST).unwrap();
        assert_eq!(end, LEGACY_REQUEST.len());
        let out = String::from_utf8(offer_to_sdk(&LEGACY_REQUEST[..end]).unwrap()).unwrap();
        assert!(out.contains("\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n"), "{out}");
        assert!(!out.contains("websocket.v1"), "{out}");
        // Everything else byte for byte, the blank line kept.
        assert!(out.starts_with("GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n") && out.ends_with("Version: 13\r\n\r\n"));
        assert!(out.contains("Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"));
    }

    #[test]
    fn a_request_that_offers_the_sdks_name_or_neither_is_left_alone() {
        let both = b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1\r\n\r\n";
        assert_eq!(offer_to_sdk(both), None);
        let none = b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: mqtt\r\n\r\n";
        assert_eq!(offer_to_sdk(none), None);
        assert_eq!(offer_to_sdk(b"GET / HTTP/1.1\r\n\r\n"), None);
        assert_eq!(head_end(b"GET / HTTP/1.1\r\nHost: x\r\n"), None, "not yet whole");
    }

    #[test]
    fn the_sdks_answer_names_the_legacy_protocol_for_a_legacy_client() {
        let answer = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\
sec-websocket-accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n\r\n";
        let out = String::from_utf8(answer_legacy(answer)).unwrap();
        assert!(out.contains("\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n"), "{out}");
        assert!(out.contains("sec-websocket-accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n\r\n"), "{out}");
    }
}
