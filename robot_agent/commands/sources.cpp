#include "robot_agent/commands/sources.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include <boost/json.hpp>

#include "common/json_text.h"
#include "common/map_io.h"
#include "common/output_file.h"
#include "mapping/engines.h"
#include "mapping/layer_render.h"
#include "mapping/offline_site.h"
#include "mapping/source_fusion.h"
#include "wire/frame_file.h"
#include "robot_agent/progress.h"
#include "wire/map_conversions.h"
#include "wire/sensor_conversions.h"

namespace sonomap::agent {
namespace {

namespace fs = std::filesystem;

int Fail(const std::string& message) {
  std::fprintf(stderr, "sonomap-agent sources: %s\n", message.c_str());
  return 1;
}

int Usage(const std::string& message) {
  std::fprintf(stderr, "sonomap-agent sources: %s\n", message.c_str());
  return 2;
}

// The comma-separated engine names of --engines, each checked.
Result<std::vector<std::string>> EngineList(const std::string& text) {
  std::vector<std::string> names;
  std::stringstream in(text);
  for (std::string name; std::getline(in, name, ',');) {
    if (!mapping::FindEngine(name))
      return Status::Error("--engines: expected names from " + mapping::EngineNameList() + ", got \"" + name + "\"");
    names.push_back(name);
  }
  if (names.empty()) return Status::Error("--engines: expected one or more of " + mapping::EngineNameList());
  return names;
}

Status WriteFile(const std::string& path, const std::string& bytes) {
  PendingOutput pending(path);
  std::ofstream out(pending.path(), std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) return Status::Error(path + ": cannot write");
  return pending.Commit();
}

}  // namespace

const std::vector<CliOption> kSourcesOptions = {
    {"out", "DIR", "folder for ENGINE.sources.json (REST's source list) and ENGINE.png (its map) per engine, and with "
                   "several files ENGINE.session-N.sources.json and ENGINE.changes-M-N.json; of several engines, the same for "
                   "fused (their answers as one: the sources more likely right than not), and fused.candidates.json (every "
                   "fused source, the doubtful too: REST's ?min_confidence=0); files of those names are replaced", ""},
    {"engines", "LIST", "engines to run, comma-separated (intensity, raytrace, raytrace_plain, triangulation)", "all"},
    {"params", "FILE.json", "the site's engine parameters, as POST /api/v1/sites/SITE/rebuild takes them in \"parameters\"", "{}: defaults"},
    {"map", "FILE.yaml", "the site's prior map (ROS map_server YAML), when the first Hello carries none", "the first Hello's"},
    {"site", "NAME", "the site's name (in the pictures' titles)", "the first Hello's site, else \"offline\""},
    {"robot", "ID", "the robot's id (in the pictures' titles)", "the Hello's robot_id, else \"file\""},
    {"quiet", "", "no progress output", ""},
};

int RunSources(const CliArgs& args) {
  const std::vector<std::string>& files = args.positional();
  if (files.empty()) return Usage("one or more frames files are required: sources FILE... --out DIR (see --help)");
  const auto out = args.Get("out");
  if (!out) return Usage("--out DIR is required: the folder for the sources and pictures");
  std::vector<std::string> inputs = files;
  for (const char* flag : {"params", "map"})
    if (const auto v = args.Get(flag)) inputs.push_back(*v);
  std::vector<std::string> engines;
  if (const auto list = args.Get("engines")) {
    auto parsed = EngineList(*list);
    if (!parsed.ok()) return Usage(parsed.message());
    engines = std::move(parsed).value();
  }
  // The folder may exist (a run again replaces its files); each file written
  // must not be an input, a device or a recording.
  {
    std::error_code ec;
    if (fs::exists(*out, ec) && !fs::is_directory(*out, ec)) return Fail("--out " + *out + ": exists and is not a folder");
    for (const auto& name : engines.empty() ? mapping::EngineNames() : engines)
      for (const char* suffix : {".sources.json", ".png"})
        if (const Status s = CheckOutputPath("--out", (fs::path(*out) / (name + suffix)).string(), inputs); !s.ok())
          return Fail(s.message());
    fs::create_directories(*out, ec);  // before the work, so that it is not lost to a folder that cannot be made
    if (ec) return Fail("--out " + *out + ": cannot create: " + ec.message());
  }
  mapping::SiteContext site;
  site.site_id = 1;
  if (const auto params = args.Get("params")) {
    std::ifstream in(*params);
    if (!in) return Fail("--params " + *params + ": cannot open");
    std::stringstream text;
    text << in.rdbuf();
    site.parameters = text.str();
    if (const Status s = mapping::ValidateEngineParameters(site.parameters); !s.ok())
      return Fail("--params " + *params + ": " + s.message());
  }
  bool have_map = false;
  if (const auto map = args.Get("map")) {
    auto loaded = LoadMap(*map);
    if (!loaded.ok()) return Fail("--map: " + loaded.message());
    site.prior_map = std::move(loaded).value();
    have_map = true;
  }

  std::unique_ptr<mapping::OfflineSite> offline;
  std::string robot, last_session;
  uint64_t frames = 0;
  Progress progress("mapping", 0, args.Has("quiet"));
  double sensor_s = 0;
  for (size_t i = 0; i < files.size(); ++i) {
    const int64_t session_id = static_cast<int64_t>(i) + 1;
    auto session = wire::FrameFileSession::Open(files[i]);
    if (!session.ok()) return Fail(session.message());
    v1::Frame proto;
    std::shared_ptr<const sensor::SessionShape> shape;
    int64_t start_ns = 0;
    while (true) {
      auto more = (*session)->Next(proto);
      if (!more.ok()) return Fail(more.message());
      if (!*more) break;
      if (!offline) {  // the site is made from the first Hello
        const v1::Hello& hello = (*session)->hello();
        if (!have_map) {
          if (!hello.has_prior_map())
            return Fail(files[i] + ": its Hello carries no prior map; give the site's with --map FILE.yaml");
          auto grid = FromProto(hello.prior_map());
          if (!grid.ok()) return Fail(files[i] + ": hello.prior_map: " + grid.message());
          site.prior_map = std::move(grid).value();
        }
        site.site = args.GetOr("site", hello.site().empty() ? "offline" : hello.site());
        auto made = mapping::OfflineSite::Create(site, engines);
        if (!made.ok()) return Fail(made.message());
        offline = std::move(made).value();
      }
      if (!shape) {
        shape = std::make_shared<const sensor::SessionShape>((*session)->shape());
        robot = args.GetOr("robot", (*session)->hello().robot_id().empty() ? "file" : (*session)->hello().robot_id());
        start_ns = proto.time_unix_ns();
      }
      offline->AddFrame({session_id, robot, shape}, sensor::FromProto(proto));
      ++frames;
      progress.Update(sensor_s + static_cast<double>(proto.time_unix_ns() - start_ns) * 1e-9);
    }
    if (!offline) return Fail(files[i] + ": no frames");
    offline->EndSession(session_id);
    sensor_s += static_cast<double>(proto.time_unix_ns() - start_ns) * 1e-9;
    // As REST titles a picture after the site's last session ("closed": ended by its agent).
    last_session = "session " + std::to_string(session_id) + " (" + robot + ", closed)";
  }
  progress.Finish(sensor_s);

  std::printf("mapped %llu frames of %zu session%s on site %s\n", static_cast<unsigned long long>(frames), files.size(),
              files.size() == 1 ? "" : "s", offline->context().site.c_str());
  // Every engine's answer, then (of several engines) the fused one.
  std::vector<std::string> methods;
  for (const auto& engine : offline->engines()) methods.push_back(engine->name());
  if (methods.size() > 1) methods.push_back(mapping::kFusedMethod);
  for (const std::string& name : methods) {
    const mapping::MappingEngine* engine = offline->Find(name);
    const auto listed = offline->ListedSources(name);
    const std::string json_path = (fs::path(*out) / (name + ".sources.json")).string();
    // Byte for byte REST's answer: the list, serialized, and a newline.
    if (const Status s = WriteFile(json_path, JsonText(boost::json::array(listed.begin(), listed.end())) + "\n");
        !s.ok())
      return Fail(s.message());
    size_t doubtful = 0;
    if (name == mapping::kFusedMethod) {  // and every candidate, the doubtful too (REST's ?min_confidence=0)
      const auto all = offline->ListedSources(name, std::nullopt, 0.0);
      doubtful = all.size() - listed.size();
      if (const Status s = WriteFile((fs::path(*out) / (name + ".candidates.json")).string(),
                                     JsonText(boost::json::array(all.begin(), all.end())) + "\n");
          !s.ok())
        return Fail(s.message());
    }
    const auto names = engine ? engine->LayerNames() : std::vector<std::string>{};
    // An engine without input draws no picture (REST's PNG answers 404 with its note).
    std::string picture = names.empty() ? "no layers" : "no picture";
    if (!names.empty() && engine->Note().empty()) {
      auto layer = engine->Layer(names.front());
      if (!layer.ok()) return Fail(name + ": " + layer.message());
      auto png = mapping::RenderLayerPng(offline->context().prior_map, offline->context().site, std::move(layer).value(),
                                         engine->MapSources(), {}, "none", last_session, engine->EmptyReason());
      if (!png.ok()) return Fail(name + ": cannot render the map: " + png.message());
      picture = (fs::path(*out) / (name + ".png")).string();
      if (const Status s = WriteFile(picture, *png); !s.ok()) return Fail(s.message());
    }
    // Several sessions: each one's sources at its end (REST's ?session=N),
    // and what changed from each to the next (REST's changes).
    for (size_t k = 1; files.size() > 1 && k <= files.size(); ++k) {
      const auto heard = offline->ListedSources(name, static_cast<int64_t>(k));
      const std::string path = (fs::path(*out) / (name + ".session-" + std::to_string(k) + ".sources.json")).string();
      if (const Status s = WriteFile(path, JsonText(boost::json::array(heard.begin(), heard.end())) + "\n"); !s.ok())
        return Fail(s.message());
      if (k == 1) continue;
      auto changes = offline->Changes(name, static_cast<int64_t>(k - 1), static_cast<int64_t>(k));
      if (!changes.ok()) return Fail(name + ": " + changes.message());
      const std::string changes_path =
          (fs::path(*out) / (name + ".changes-" + std::to_string(k - 1) + "-" + std::to_string(k) + ".json")).string();
      if (const Status s = WriteFile(changes_path, JsonText(*changes) + "\n"); !s.ok()) return Fail(s.message());
    }
    std::string note = engine ? engine->Note() : "";
    if (engine && note.empty()) note = engine->EmptyReason();
    const auto add = [&note](const std::string& more) { note += (note.empty() ? "" : "; ") + more; };
    if (doubtful) add(std::to_string(doubtful) + " doubtful beside them: " + name + ".candidates.json");
    if (const uint64_t errors = offline->Errors(name)) add(std::to_string(errors) + " frames it could not use");
    std::printf("  %-15s %2zu source%s  %s, %s%s\n", name.c_str(), listed.size(), listed.size() == 1 ? " " : "s",
                json_path.c_str(), picture.c_str(), note.empty() ? "" : ("  (" + note + ")").c_str());
  }
  return 0;
}

}  // namespace sonomap::agent
