//! Where the bridged messages go: an MCAP file, a Foxglove WebSocket server, or both on one context.

use std::sync::Arc;

use foxglove::Context;

/// An MCAP file for everything logged on `ctx`: zstd chunks of 4 MiB (what the frame queue uses), a summary
/// with message indexes, so Foxglove and the mcap tools seek in it. Refuses to replace an existing file.
pub fn mcap_file(
    ctx: &Arc<Context>,
    path: &std::path::Path,
) -> Result<foxglove::McapWriterHandle<std::io::BufWriter<std::fs::File>>, foxglove::FoxgloveError> {
    let options = foxglove::McapWriteOptions::default()
        .chunk_size(Some(4 << 20))
        .compression(Some(foxglove::McapCompression::Zstd))
        .library(format!("lookaround {}", env!("CARGO_PKG_VERSION")));
    ctx.mcap_writer_with_options(options)
        .create_new_buffered_file(path)
}

/// Messages a slow WebSocket client may fall behind by before the oldest are dropped for it (so a stalled
/// viewer holds at most this many frames, ~1 MB each at 640×480, not the SDK's default 1024).
pub const CLIENT_BACKLOG: usize = 64;

/// A Foxglove WebSocket server for everything logged on `ctx`, listening on `host:port` (port 0: any free
/// port; [`foxglove::WebSocketServerHandle::port`] says which).
pub fn serve(
    ctx: &Arc<Context>,
    host: &str,
    port: u16,
) -> Result<foxglove::WebSocketServerHandle, foxglove::FoxgloveError> {
    ctx.websocket_server()
        .name("lookaround")
        .bind(host, port)
        .message_backlog_size(CLIENT_BACKLOG)
        .start_blocking()
}
