// Read MCAP files with Foxglove's @mcap/core indexed reader, CRCs validated, as Foxglove does.
// Usage: node read_mcap.mjs FILE...   Prints one JSON line per file:
// {"file", "messages", "statistics", "channels", "attachments", "metadata", "topics"}
// and exits 1 (with the error on stderr) if a file cannot be read.
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";

const decompressHandlers = {
  zstd: (data, size) => decompress(data, new Uint8Array(Number(size))),
};

async function readOne(path) {
  const fh = await open(path, "r");
  try {
    const readable = {
      size: async () => BigInt((await fh.stat()).size),
      read: async (offset, length) => {
        const buf = new Uint8Array(Number(length));
        const { bytesRead } = await fh.read(buf, 0, Number(length), Number(offset));
        if (bytesRead !== Number(length)) throw new Error(`short read at ${offset}`);
        return buf;
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    const topics = {};
    let messages = 0;
    for await (const m of reader.readMessages({ validateCrcs: true })) {
      const topic = reader.channelsById.get(m.channelId).topic;
      topics[topic] = (topics[topic] ?? 0) + 1;
      messages += 1;
    }
    let attachments = 0;
    for await (const a of reader.readAttachments({ validateCrcs: true })) {
      attachments += a.data.byteLength > 0 ? 1 : 0;
    }
    let metadata = 0;
    for await (const m of reader.readMetadata()) {
      metadata += m.metadata.size > 0 ? 1 : 0;
    }
    return {
      file: path,
      messages,
      statistics: Number(reader.statistics?.messageCount ?? -1),
      channels: reader.channelsById.size,
      chunks: reader.chunkIndexes.length,
      attachments,
      metadata,
      topics,
    };
  } finally {
    await fh.close();
  }
}

let failed = false;
for (const path of process.argv.slice(2)) {
  try {
    console.log(JSON.stringify(await readOne(path)));
  } catch (error) {
    console.error(`${path}: ${error.message}`);
    failed = true;
  }
}
process.exit(failed ? 1 : 0);
