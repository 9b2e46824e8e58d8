#include "robot_agent/bag/bag_file.h"

#include <bzlib.h>
#include <lz4frame.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <map>
#include <optional>
#include <string_view>

namespace sonomap::bag {

namespace {

constexpr std::string_view kMagic = "#ROSBAG V2.0\n";
// rosbag writes chunks of 768 KiB; this bounds what a damaged size field can
// make the reader allocate.
constexpr uint64_t kMaxChunkBytes = uint64_t{1} << 30;
constexpr uint64_t kMaxHeaderBytes = uint64_t{64} << 20;

enum Op : uint8_t { kMessageData = 2, kBagHeader = 3, kIndexData = 4, kChunk = 5, kChunkInfo = 6, kConnection = 7 };

uint32_t LoadU32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

// One record in memory: [header_len][header][data_len][data] at `at`.
struct Record {
  RecordHeader header;
  std::span<const uint8_t> data;
  uint8_t op = 0;
};

// Parses the record at `at` of `bytes` and moves `at` past it; false when it
// does not fit or its header is malformed.
bool ParseRecord(std::span<const uint8_t> bytes, size_t& at, Record& out) {
  if (bytes.size() - at < 4) return false;
  const uint32_t header_len = LoadU32(bytes.data() + at);
  if (header_len > bytes.size() - at - 4) return false;
  if (!ParseRecordHeader(bytes.subspan(at + 4, header_len), out.header)) return false;
  size_t p = at + 4 + header_len;
  if (bytes.size() - p < 4) return false;
  const uint32_t data_len = LoadU32(bytes.data() + p);
  p += 4;
  if (data_len > bytes.size() - p) return false;
  out.data = bytes.subspan(p, data_len);
  at = p + data_len;
  const auto op = out.header.Get("op");
  if (!op || op->size() != 1) return false;
  out.op = static_cast<uint8_t>((*op)[0]);
  return true;
}

std::string At(uint64_t offset) { return "byte " + std::to_string(offset); }

}  // namespace

std::optional<std::string_view> RecordHeader::Get(std::string_view name) const {
  for (const auto& [n, v] : fields)
    if (n == name) return v;
  return std::nullopt;
}

std::optional<uint64_t> RecordHeader::Number(std::string_view name, size_t bytes) const {
  const auto v = Get(name);
  if (!v || v->size() != bytes || bytes > 8) return std::nullopt;
  uint64_t n = 0;
  std::memcpy(&n, v->data(), bytes);  // little-endian, as this machine
  return n;
}

std::optional<int64_t> RecordHeader::TimeNs(std::string_view name) const {
  const auto v = Get(name);
  if (!v || v->size() != 8) return std::nullopt;
  const auto* p = reinterpret_cast<const uint8_t*>(v->data());
  return static_cast<int64_t>(LoadU32(p)) * 1000000000 + LoadU32(p + 4);
}

bool ParseRecordHeader(std::span<const uint8_t> bytes, RecordHeader& out) {
  out.fields.clear();
  size_t at = 0;
  while (at < bytes.size()) {
    if (bytes.size() - at < 4) return false;
    const uint32_t n = LoadU32(bytes.data() + at);
    at += 4;
    if (n > bytes.size() - at) return false;
    const std::string_view field(reinterpret_cast<const char*>(bytes.data() + at), n);
    at += n;
    const size_t eq = field.find('=');
    if (eq == std::string_view::npos) return false;
    out.fields.push_back({field.substr(0, eq), field.substr(eq + 1)});
  }
  return true;
}

bool ParseConnection(uint32_t id, std::span<const uint8_t> data, BagConnection& out) {
  RecordHeader fields;
  if (!ParseRecordHeader(data, fields) || !fields.Get("topic") || !fields.Get("type") || !fields.Get("message_definition"))
    return false;
  out.id = id;
  out.topic = std::string(*fields.Get("topic"));
  out.type = std::string(*fields.Get("type"));
  out.md5sum = std::string(fields.Get("md5sum").value_or(""));
  out.definition = std::string(*fields.Get("message_definition"));
  return true;
}

BagFile::~BagFile() {
  if (file_) std::fclose(file_);
}

namespace {

// Reads [offset, offset + n) of the file; false past its end.
bool ReadAt(FILE* f, uint64_t offset, uint64_t n, std::vector<uint8_t>& out) {
  out.resize(n);
  if (fseeko(f, static_cast<off_t>(offset), SEEK_SET) != 0) return false;
  return n == 0 || std::fread(out.data(), 1, n, f) == n;
}

// A record of the file at `offset` into `buffer` (its header and data),
// checked to lie inside the file.
Result<Record> ReadFileRecord(FILE* f, uint64_t file_bytes, uint64_t offset, std::vector<uint8_t>& buffer,
                              const std::string& path, const std::string& what) {
  auto cut = [&] { return Status::Error(path + ": " + what + " at " + At(offset) + " runs past the end of the file (" +
                                        std::to_string(file_bytes) + " bytes): the bag is cut short; "
                                        "`rosbag reindex` repairs what is left"); };
  std::vector<uint8_t> word;
  if (offset + 4 > file_bytes || !ReadAt(f, offset, 4, word)) return cut();
  const uint64_t header_len = LoadU32(word.data());
  if (header_len > kMaxHeaderBytes) return Status::Error(path + ": " + what + " at " + At(offset) + ": a header of " +
                                                         std::to_string(header_len) + " bytes (damaged)");
  if (offset + 8 + header_len > file_bytes || !ReadAt(f, offset + 4 + header_len, 4, word)) return cut();
  const uint64_t data_len = LoadU32(word.data());
  const uint64_t total = 8 + header_len + data_len;
  if (data_len > kMaxChunkBytes) return Status::Error(path + ": " + what + " at " + At(offset) + ": " +
                                                      std::to_string(data_len) + " bytes of data (damaged)");
  if (offset + total > file_bytes || !ReadAt(f, offset, total, buffer)) return cut();
  Record r;
  size_t at = 0;
  if (!ParseRecord(buffer, at, r)) return Status::Error(path + ": " + what + " at " + At(offset) + ": a malformed record header");
  return r;
}

}  // namespace

Result<std::unique_ptr<BagFile>> BagFile::Open(const std::string& path) {
  std::unique_ptr<BagFile> bag(new BagFile);
  bag->path_ = path;
  bag->file_ = std::fopen(path.c_str(), "rb");
  if (!bag->file_) return Status::Error(path + ": cannot open: " + std::strerror(errno));
  if (fseeko(bag->file_, 0, SEEK_END) != 0) return Status::Error(path + ": cannot seek");
  bag->file_bytes_ = static_cast<uint64_t>(ftello(bag->file_));
  std::vector<uint8_t> buffer;
  if (!ReadAt(bag->file_, 0, std::min<uint64_t>(kMagic.size(), bag->file_bytes_), buffer) ||
      std::string_view(reinterpret_cast<const char*>(buffer.data()), buffer.size()) != kMagic) {
    const std::string start(buffer.begin(), std::find(buffer.begin(), buffer.end(), '\n'));
    if (start.rfind("#ROSBAG V", 0) == 0)
      return Status::Error(path + ": a " + start.substr(1) + " bag; Sonomap reads format 2.0 (`rosbag fix` converts older ones)");
    return Status::Error(path + ": not a ROS bag: it does not start with \"#ROSBAG V2.0\"");
  }
  const std::string& p = bag->path_;
  auto header = ReadFileRecord(bag->file_, bag->file_bytes_, kMagic.size(), buffer, p, "the bag header");
  if (!header.ok()) return header.status();
  const auto index_pos = header->header.Number("index_pos", 8);
  const auto conn_count = header->header.Number("conn_count", 4);
  const auto chunk_count = header->header.Number("chunk_count", 4);
  if (header->op != kBagHeader || !index_pos || !conn_count || !chunk_count)
    return Status::Error(p + ": the bag header at " + At(kMagic.size()) + " lacks index_pos, conn_count or chunk_count");
  if (*index_pos == 0)
    return Status::Error(p + ": the bag is not indexed (its recording did not end cleanly): run `rosbag reindex " + p +
                         "` and import the result");
  if (*index_pos >= bag->file_bytes_)
    return Status::Error(p + ": cut short: its index starts at " + At(*index_pos) + ", past the end of the file (" +
                         std::to_string(bag->file_bytes_) + " bytes); `rosbag reindex` repairs what is left");

  // The index: the connections, then one entry per chunk.
  uint64_t at = *index_pos;
  for (uint64_t i = 0; i < *conn_count; ++i) {
    auto r = ReadFileRecord(bag->file_, bag->file_bytes_, at, buffer, p, "connection " + std::to_string(i) + " of the index");
    if (!r.ok()) return r.status();
    const auto id = r->header.Number("conn", 4);
    BagConnection c;
    if (r->op != kConnection || !id || !ParseConnection(static_cast<uint32_t>(*id), r->data, c))
      return Status::Error(p + ": index record at " + At(at) + ": expected a connection (conn, topic, type, message_definition)");
    for (const auto& other : bag->connections_)
      if (other.id == c.id) return Status::Error(p + ": index record at " + At(at) + ": connection " + std::to_string(c.id) + " twice");
    bag->connections_.push_back(std::move(c));
    at += buffer.size();
  }
  for (uint64_t i = 0; i < *chunk_count; ++i) {
    auto r = ReadFileRecord(bag->file_, bag->file_bytes_, at, buffer, p, "chunk entry " + std::to_string(i) + " of the index");
    if (!r.ok()) return r.status();
    const auto position = r->header.Number("chunk_pos", 8);
    const auto count = r->header.Number("count", 4);
    if (r->op != kChunkInfo || !position || !count || r->data.size() != *count * 8 || *position >= *index_pos)
      return Status::Error(p + ": index record at " + At(at) + ": expected a chunk entry (chunk_pos before the index, count)");
    ChunkInfo info;
    info.position = *position;
    for (uint64_t k = 0; k < *count; ++k) {
      const uint32_t conn = LoadU32(r->data.data() + 8 * k), n = LoadU32(r->data.data() + 8 * k + 4);
      auto c = std::find_if(bag->connections_.begin(), bag->connections_.end(), [conn](const auto& c) { return c.id == conn; });
      if (c == bag->connections_.end())
        return Status::Error(p + ": index record at " + At(at) + ": chunk entry names connection " + std::to_string(conn) +
                             ", which the index does not hold");
      c->messages += n;
      info.counts.push_back({conn, n});
    }
    bag->chunks_.push_back(std::move(info));
    at += buffer.size();
  }
  std::sort(bag->chunks_.begin(), bag->chunks_.end(), [](const auto& a, const auto& b) { return a.position < b.position; });
  return bag;
}

Status BagFile::ForEach(const std::function<Status(const BagMessage&)>& visit, const std::function<void(uint64_t)>& progress) {
  std::vector<uint8_t> record_bytes, plain;
  std::map<uint32_t, uint32_t> counted;
  for (const ChunkInfo& chunk : chunks_) {
    const std::string where = path_ + ": chunk at " + At(chunk.position);
    auto r = ReadFileRecord(file_, file_bytes_, chunk.position, record_bytes, path_, "the chunk");
    if (!r.ok()) return r.status();
    const auto compression = r->header.Get("compression");
    const auto size = r->header.Number("size", 4);
    if (r->op != kChunk || !compression || !size) return Status::Error(where + ": expected a chunk record (compression, size)");
    if (*size > kMaxChunkBytes)
      return Status::Error(where + ": declares " + std::to_string(*size) + " bytes uncompressed (more than 1 GiB: damaged)");
    std::span<const uint8_t> records;
    if (*compression == "none") {
      if (r->data.size() != *size) return Status::Error(where + ": holds " + std::to_string(r->data.size()) +
                                                        " bytes, its header says " + std::to_string(*size));
      records = r->data;
    } else if (*compression == "bz2") {
      plain.resize(*size);
      unsigned int got = static_cast<unsigned int>(*size);
      const int rc = BZ2_bzBuffToBuffDecompress(reinterpret_cast<char*>(plain.data()), &got,
                                                const_cast<char*>(reinterpret_cast<const char*>(r->data.data())),
                                                static_cast<unsigned int>(r->data.size()), 0, 0);
      if (rc != BZ_OK || got != *size)
        return Status::Error(where + ": its bz2 data does not decompress to the " + std::to_string(*size) + " bytes it declares");
      records = plain;
    } else if (*compression == "lz4") {
      plain.resize(*size);
      LZ4F_dctx* ctx = nullptr;
      if (LZ4F_isError(LZ4F_createDecompressionContext(&ctx, LZ4F_VERSION))) return Status::Error(where + ": lz4 unavailable");
      size_t out_at = 0, in_at = 0;
      size_t rc = 1;
      while (rc != 0 && in_at < r->data.size() && out_at < plain.size()) {
        size_t out_n = plain.size() - out_at, in_n = r->data.size() - in_at;
        rc = LZ4F_decompress(ctx, plain.data() + out_at, &out_n, r->data.data() + in_at, &in_n, nullptr);
        if (LZ4F_isError(rc)) break;
        out_at += out_n, in_at += in_n;
      }
      LZ4F_freeDecompressionContext(ctx);
      if (LZ4F_isError(rc) || out_at != plain.size())
        return Status::Error(where + ": its lz4 data does not decompress to the " + std::to_string(*size) + " bytes it declares");
      records = plain;
    } else {
      return Status::Error(where + ": compression \"" + std::string(*compression) + "\" (expected none, bz2 or lz4)");
    }
    counted.clear();
    Record m;
    for (size_t at = 0; at < records.size();) {
      const size_t record_at = at;
      if (!ParseRecord(records, at, m))
        return Status::Error(where + ": the record at " + std::to_string(record_at) + " of its data is malformed or runs past it");
      if (m.op == kConnection) continue;
      const auto conn = m.header.Number("conn", 4);
      const auto time = m.header.TimeNs("time");
      if (m.op != kMessageData || !conn || !time)
        return Status::Error(where + ": the record at " + std::to_string(record_at) + " of its data is not a message (op " +
                             std::to_string(m.op) + ")");
      auto c = std::find_if(connections_.begin(), connections_.end(), [&](const auto& c) { return c.id == *conn; });
      if (c == connections_.end())
        return Status::Error(where + ": a message of connection " + std::to_string(*conn) + ", which the index does not hold");
      ++counted[c->id];
      SONOMAP_RETURN_IF_ERROR(visit(BagMessage{&*c, *time, m.data}));
    }
    // Its messages, connection by connection, must be what the index says.
    std::map<uint32_t, uint32_t> expected(chunk.counts.begin(), chunk.counts.end());
    for (const auto& c : connections_)
      if (counted[c.id] != expected[c.id])
        return Status::Error(where + ": holds " + std::to_string(counted[c.id]) + " messages of " + c.topic +
                             ", the index says " + std::to_string(expected[c.id]));
    if (progress) progress(chunk.position + record_bytes.size());
  }
  return OkStatus();
}

}  // namespace sonomap::bag
