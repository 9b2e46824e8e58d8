#include "wire/frame_file.h"

#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/util/delimited_message_util.h>

#include <fcntl.h>
#include <unistd.h>

#include <zstd.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <cstring>
#include <limits>
#include <vector>

#include "wire/sensor_conversions.h"
#include "wire/validation.h"

namespace sonomap::wire {

// A zstd stream written through to the file, as a streambuf.
class FrameFileWriter::Compressor : public std::streambuf {
 public:
  explicit Compressor(std::ostream& sink) : sink_(sink), context_(ZSTD_createCCtx()), in_(ZSTD_CStreamInSize()), out_(ZSTD_CStreamOutSize()) {
    ZSTD_CCtx_setParameter(context_, ZSTD_c_compressionLevel, 9);
    setp(in_.data(), in_.data() + in_.size());
  }
  ~Compressor() override { ZSTD_freeCCtx(context_); }
  // Ends the stream; false when a write failed.
  bool Finish() { return Drain(ZSTD_e_end); }

 protected:
  int_type overflow(int_type c) override {
    if (!Drain(ZSTD_e_continue)) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }

 private:
  bool Drain(ZSTD_EndDirective mode) {
    ZSTD_inBuffer input{pbase(), static_cast<size_t>(pptr() - pbase()), 0};
    while (true) {
      ZSTD_outBuffer output{out_.data(), out_.size(), 0};
      const size_t left = ZSTD_compressStream2(context_, &output, &input, mode);
      if (ZSTD_isError(left)) return false;
      sink_.write(out_.data(), static_cast<std::streamsize>(output.pos));
      if (!sink_) return false;
      if (mode == ZSTD_e_end ? left == 0 : input.pos == input.size) break;
    }
    setp(in_.data(), in_.data() + in_.size());
    return true;
  }
  std::ostream& sink_;
  ZSTD_CCtx* context_;
  std::vector<char> in_, out_;
};

// A zstd stream read from the file, as a streambuf; error() says why it
// ended early (a corrupt or cut stream), empty at its clean end.
class FrameFileReader::Decompressor : public std::streambuf {
 public:
  explicit Decompressor(std::istream& source)
      : source_(source), context_(ZSTD_createDCtx()), in_(ZSTD_DStreamInSize()), out_(ZSTD_DStreamOutSize()) {}
  ~Decompressor() override { ZSTD_freeDCtx(context_); }
  const std::string& error() const { return error_; }

 protected:
  int_type underflow() override {
    if (gptr() < egptr()) return traits_type::to_int_type(*gptr());
    while (error_.empty()) {
      if (input_.pos == input_.size) {
        source_.read(in_.data(), static_cast<std::streamsize>(in_.size()));
        const auto got = static_cast<size_t>(source_.gcount());
        if (got == 0) {
          if (!frame_done_) error_ = "its zstd stream is cut short";
          return traits_type::eof();
        }
        input_ = {in_.data(), got, 0};
      }
      ZSTD_outBuffer output{out_.data(), out_.size(), 0};
      const size_t left = ZSTD_decompressStream(context_, &output, &input_);
      if (ZSTD_isError(left)) {
        error_ = std::string("its zstd stream is corrupt: ") + ZSTD_getErrorName(left);
        return traits_type::eof();
      }
      frame_done_ = left == 0;
      if (output.pos > 0) {
        setg(out_.data(), out_.data(), out_.data() + output.pos);
        return traits_type::to_int_type(*gptr());
      }
    }
    return traits_type::eof();
  }

 private:
  std::istream& source_;
  ZSTD_DCtx* context_;
  std::vector<char> in_, out_;
  ZSTD_inBuffer input_{nullptr, 0, 0};
  bool frame_done_ = false;
  std::string error_;
};

FrameFileWriter::FrameFileWriter(const std::string& path) : output_(path) {}
FrameFileWriter::~FrameFileWriter() = default;
FrameFileReader::FrameFileReader() = default;

Result<std::unique_ptr<FrameFileWriter>> FrameFileWriter::Create(const std::string& path) {
  std::unique_ptr<FrameFileWriter> w(new FrameFileWriter(path));
  w->out_.open(w->output_.path(), std::ios::binary | std::ios::trunc);
  if (!w->out_) return Status::Error(path + ": cannot write");
  if (path.size() > 4 && path.compare(path.size() - 4, 4, ".zst") == 0) {
    w->compressor_ = std::make_unique<Compressor>(w->out_);
    w->compressed_ = std::make_unique<std::ostream>(w->compressor_.get());
    w->sink_ = w->compressed_.get();
  }
  w->sink_->write(kFrameFileMagic, static_cast<std::streamsize>(std::strlen(kFrameFileMagic)));
  return w;
}

Status FrameFileWriter::Write(const v1::AgentMessage& message) {
  if (!google::protobuf::util::SerializeDelimitedToOstream(message, sink_) || !*sink_)
    return Status::Error(output_.target() + ": write failed");
  return OkStatus();
}

namespace {
Status SyncPath(const std::string& path, const std::string& what) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status::Error(what + ": cannot open to sync: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  if (rc != 0) return Status::Error(what + ": sync failed: " + std::strerror(error));
  return OkStatus();
}
}  // namespace

Status FrameFileWriter::Close(bool durable) {
  if (compressor_) {
    compressed_->flush();
    if (!*compressed_ || !compressor_->Finish()) return Status::Error(output_.target() + ": write failed");
  }
  out_.close();
  if (!out_) return Status::Error(output_.target() + ": write failed");
  if (durable) SONOMAP_RETURN_IF_ERROR(SyncPath(output_.path(), output_.target()));
  SONOMAP_RETURN_IF_ERROR(output_.Commit());
  if (!durable) return OkStatus();
  const std::string folder = std::filesystem::path(output_.target()).parent_path().string();
  return SyncPath(folder.empty() ? "." : folder, output_.target() + "'s folder");
}

Result<std::unique_ptr<FrameFileReader>> FrameFileReader::Open(const std::string& path) {
  std::unique_ptr<FrameFileReader> r(new FrameFileReader());
  r->path_ = path;
  r->in_.open(path, std::ios::binary);
  if (!r->in_) return Status::Error(path + ": cannot open");
  // A zstd stream (its frame's magic number, little-endian) is read through.
  char zstd[4] = {};
  r->in_.read(zstd, 4);
  if (r->in_.gcount() == 4 && static_cast<uint8_t>(zstd[0]) == 0x28 && static_cast<uint8_t>(zstd[1]) == 0xb5 &&
      static_cast<uint8_t>(zstd[2]) == 0x2f && static_cast<uint8_t>(zstd[3]) == 0xfd) {
    r->in_.seekg(0);
    r->decompressor_ = std::make_unique<Decompressor>(r->in_);
    r->decompressed_ = std::make_unique<std::istream>(r->decompressor_.get());
    r->source_ = r->decompressed_.get();
  } else {
    r->in_.clear();
    r->in_.seekg(0);
  }
  char magic[32] = {};
  const size_t n = std::strlen(kFrameFileMagic);
  r->source_->read(magic, static_cast<std::streamsize>(n));
  // Every version this agent reads; their first lines are all n bytes long.
  static constexpr const char* kRead[] = {kFrameFileMagic, kFrameFileMagicV2, kFrameFileMagicV1};
  static_assert(std::all_of(std::begin(kRead), std::end(kRead), [](const char* m) {
    return std::char_traits<char>::length(m) == std::char_traits<char>::length(kFrameFileMagic);
  }));
  if (r->decompressor_ && !r->decompressor_->error().empty()) return Status::Error(path + ": " + r->decompressor_->error());
  if (static_cast<size_t>(r->source_->gcount()) != n ||
      std::none_of(std::begin(kRead), std::end(kRead), [&](const char* m) { return std::memcmp(magic, m, n) == 0; })) {
    const bool newer = std::strncmp(magic, "sonomap-frames/", 15) == 0;
    return Status::Error(path + (newer ? ": a frames file of a version this agent does not read (it reads sonomap-frames/1 to /3)"
                                       : ": not a frames file (expected it to start with \"sonomap-frames/3\", \"/2\" or \"/1\")"));
  }
  r->stream_ = std::make_unique<google::protobuf::io::IstreamInputStream>(r->source_);
  return r;
}

FrameFileReader::~FrameFileReader() = default;

Result<bool> FrameFileReader::Next(v1::AgentMessage& message) {
  message.Clear();  // the delimited parser merges into what is there
  bool clean_eof = false;
  const int64_t offset = static_cast<int64_t>(std::strlen(kFrameFileMagic)) + stream_->ByteCount();
  const bool parsed = google::protobuf::util::ParseDelimitedFromZeroCopyStream(&message, stream_.get(), &clean_eof);
  const std::string at = path_ + ": message " + std::to_string(index_) + " at byte " + std::to_string(offset) +
                         (decompressor_ ? " of its decompressed stream" : "");
  if (decompressor_ && !decompressor_->error().empty()) return Status::Error(at + ": " + decompressor_->error());
  if (!parsed) {
    if (clean_eof) return false;
    return Status::Error(at + " is truncated or corrupt");
  }
  offset_ = offset;
  ++index_;
  return true;
}

Result<std::unique_ptr<FrameFileSession>> FrameFileSession::Open(const std::string& path) {
  auto reader = FrameFileReader::Open(path);
  if (!reader.ok()) return reader.status();
  std::unique_ptr<FrameFileSession> session(new FrameFileSession());
  session->reader_ = std::move(reader).value();
  session->last_time_ = std::numeric_limits<int64_t>::min();
  return session;
}

std::string FrameFileSession::At() const {
  return reader_->path() + ": message " + std::to_string(reader_->index()) + " at byte " + std::to_string(reader_->offset());
}

Result<bool> FrameFileSession::Next(v1::Frame& frame) {
  while (true) {
    auto more = reader_->Next(message_);
    if (!more.ok()) return more.status();
    if (!*more) {
      if (ended_) return false;
      return Status::Error(reader_->path() + ": no EndSession after frame " + std::to_string(last_seq_) + " (cut short?)");
    }
    if (ended_) return Status::Error(At() + ": a message after the EndSession");
    if (message_.has_hello()) {
      if (has_hello_) return Status::Error(At() + ": a second Hello");
      hello_ = message_.hello();
      has_hello_ = true;
      v1::Hello named = hello_;
      if (named.site().empty()) named.set_site("file");
      if (named.robot_id().empty()) named.set_robot_id("file");
      auto checked = sensor::ValidateHello(named);
      if (!checked.ok()) return Status::Error(At() + ": " + checked.message());
      shape_ = std::move(checked).value();
      continue;
    }
    if (!has_hello_) return Status::Error(At() + ": expected the Hello first");
    if (message_.has_end_session()) {
      ended_ = true;
      if (message_.end_session().last_seq() != last_seq_)
        return Status::Error(At() + ": the EndSession says last_seq " + std::to_string(message_.end_session().last_seq()) +
                             " after frame " + std::to_string(last_seq_));
      continue;  // what follows must be the end of the file
    }
    if (!message_.has_frame()) return Status::Error(At() + ": neither a Hello, a Frame nor an EndSession");
    const v1::Frame& f = message_.frame();
    if (f.seq() != last_seq_ + 1)
      return Status::Error(At() + ": frame seq " + std::to_string(f.seq()) + " after " + std::to_string(last_seq_));
    if (const Status s = sensor::ValidateFrame(f, shape_, last_time_); !s.ok()) return Status::Error(At() + ": " + s.message());
    last_time_ = f.time_unix_ns();
    last_seq_ = f.seq();
    frame = f;
    return true;
  }
}

}  // namespace sonomap::wire
