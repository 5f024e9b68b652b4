// Writes an output set (output_set.hpp): a fresh sibling directory, then one
// rename of the output folder's link.
#include "output_set.hpp"

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <fcntl.h>
#include <unistd.h>

namespace codegen {
namespace {

namespace fs = std::filesystem;

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// What an earlier generator (or this one) writes into an output folder.
bool is_generated_name(const std::string& name) {
  for (const char* suffix : {"_model.hpp", "_model.cpp", "_solver.h", "_solver.cpp"}) {
    if (ends_with(name, suffix) && name.size() > std::strlen(suffix)) return true;
  }
  return false;
}

std::optional<std::string> read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The process id in a sibling's name "<prefix><pid>-...", or 0 where the name
// is not one of this output folder's.
long pid_in_name(const std::string& name, const std::string& prefix) {
  if (name.compare(0, prefix.size(), prefix) != 0) return 0;
  long pid = 0;
  size_t i = prefix.size();
  for (; i < name.size() && name[i] >= '0' && name[i] <= '9'; ++i) pid = pid * 10 + (name[i] - '0');
  return (i > prefix.size() && i < name.size() && name[i] == '-') ? pid : 0;
}

bool process_alive(long pid) { return ::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM; }

// Removes the siblings left by generators that died before they finished (a
// set directory the link does not name, a link never renamed into place). A
// live generator's are its own business: two may run at once.
void remove_stale(const fs::path& parent, const std::string& prefix, const std::string& current) {
  std::error_code ec;
  std::vector<fs::path> stale;
  for (auto it = fs::directory_iterator(parent, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const long pid = pid_in_name(name, prefix);
    if (pid > 0 && name != current && pid != ::getpid() && !process_alive(pid)) stale.push_back(it->path());
  }
  for (const fs::path& p : stale) fs::remove_all(p, ec);
}

// Removes a path on scope exit unless released: every failure path cleans up.
class Temporary {
 public:
  explicit Temporary(fs::path p) : path_(std::move(p)) {}
  Temporary(const Temporary&) = delete;
  Temporary& operator=(const Temporary&) = delete;
  ~Temporary() {
    std::error_code ignored;
    if (!path_.empty()) fs::remove_all(path_, ignored);
  }
  void release() { path_.clear(); }

 private:
  fs::path path_;
};

// Swaps two entries of one directory in one step where the system can
// (Linux renameat2); false where it cannot, with nothing changed.
bool exchange(const fs::path& a, const fs::path& b) {
#ifdef RENAME_EXCHANGE
  return ::renameat2(AT_FDCWD, a.c_str(), AT_FDCWD, b.c_str(), RENAME_EXCHANGE) == 0;
#else
  (void)a;
  (void)b;
  return false;
#endif
}

}  // namespace

void write_output_set(const std::string& dir, const std::vector<GeneratedFile>& files) {
  fs::path out = fs::absolute(fs::path(dir)).lexically_normal();
  if (!out.has_filename()) out = out.parent_path();  // "out/"
  const std::string base = out.filename().string();
  if (base.empty() || base == "." || base == "..") {
    throw OutputError("output folder " + dir + " has no name of its own (the set replaces the folder)");
  }
  const fs::path parent = out.parent_path();
  const std::string prefix = "." + base + ".nmpc-set-";
  const std::string pid = std::to_string(::getpid());
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw OutputError("cannot create " + parent.string() + ": " + ec.message());

  // The set there now: the link's target, or a plain folder to take over.
  fs::path old_set;  // empty: none
  std::string current;  // the link's target name
  const fs::file_status status = fs::symlink_status(out, ec);
  const bool plain_folder = fs::is_directory(status);
  if (fs::is_symlink(status)) {
    current = fs::read_symlink(out, ec).string();
    if (ec || pid_in_name(current, prefix) == 0) {
      throw OutputError(dir + " is a symbolic link that nmpc-codegen did not make");
    }
    if (fs::is_directory(parent / current, ec)) old_set = parent / current;
  } else if (plain_folder) {
    for (auto it = fs::directory_iterator(out, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (!it->is_symlink() && it->is_regular_file() && is_generated_name(name)) continue;
      throw OutputError(dir + " holds " + name + ", which nmpc-codegen does not write: the output " +
                        "folder is replaced as a whole, give the generator one of its own");
    }
    if (ec) throw OutputError("cannot read " + dir + ": " + ec.message());
    old_set = out;
  } else if (status.type() != fs::file_type::not_found) {
    throw OutputError(dir + " exists and is not a folder");
  }
  remove_stale(parent, prefix, current);

  // Unchanged: the same names with the same contents.
  std::vector<bool> unchanged(files.size(), false);
  bool all_unchanged = !old_set.empty();
  for (size_t i = 0; i < files.size(); ++i) {
    if (!old_set.empty()) unchanged[i] = read_file(old_set / files[i].name) == files[i].contents;
    all_unchanged = all_unchanged && unchanged[i];
  }
  if (all_unchanged) {
    size_t entries = 0;
    for (auto it = fs::directory_iterator(old_set, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
      ++entries;
    }
    if (!ec && entries == files.size()) return;
  }

  // The new set, in a fresh sibling directory.
  fs::path fresh;
  for (int k = 0;; ++k) {
    fresh = parent / (prefix + pid + "-" + std::to_string(k));
    if (fs::create_directory(fresh, ec)) break;
    if (ec || k == 1000) throw OutputError("cannot create " + fresh.string() + ": " + ec.message());
  }
  Temporary fresh_guard(fresh);
  for (size_t i = 0; i < files.size(); ++i) {
    const fs::path target = fresh / files[i].name;
    if (unchanged[i]) {
      const fs::path old = old_set / files[i].name;
      fs::create_hard_link(old, target, ec);
      if (!ec) continue;
      // No hard links here (some file systems): a copy with the old timestamp.
      if (fs::copy_file(old, target, ec)) fs::last_write_time(target, fs::last_write_time(old, ec), ec);
      if (ec) throw OutputError("cannot copy " + old.string() + ": " + ec.message());
      continue;
    }
    std::ofstream o(target, std::ios::binary | std::ios::trunc);
    o << files[i].contents;
    o.close();
    if (!o) {
      throw OutputError("cannot write " + (out / files[i].name).string() + " (into " + fresh.string() +
                        "): " + std::strerror(errno));
    }
  }

  // The switch: a link to the new set renamed over the output folder.
  const fs::path link = parent / (prefix + pid + "-link");
  fs::remove(link, ec);
  fs::create_symlink(fresh.filename(), link, ec);
  if (ec) throw OutputError("cannot create " + link.string() + ": " + ec.message());
  Temporary link_guard(link);
  if (plain_folder) {
    // A plain folder cannot be renamed over: swap it with the link in one step,
    // or (no renameat2) move it aside first. Killed between those two renames,
    // the folder is missing until the next run, never a mixed set.
    if (exchange(link, out)) {
      link_guard.release();
      fresh_guard.release();
      fs::remove_all(link, ec);  // now the old folder
      return;
    }
    const fs::path aside = parent / (prefix + pid + "-old");
    fs::rename(out, aside, ec);
    if (ec) throw OutputError("cannot move " + dir + " aside: " + ec.message());
    fs::rename(link, out, ec);
    if (ec) {
      std::error_code ignored;
      fs::rename(aside, out, ignored);
      throw OutputError("cannot rename " + link.string() + " to " + dir + ": " + ec.message());
    }
    link_guard.release();
    fresh_guard.release();
    fs::remove_all(aside, ec);
    return;
  }
  fs::rename(link, out, ec);
  if (ec) throw OutputError("cannot rename " + link.string() + " to " + dir + ": " + ec.message());
  link_guard.release();
  fresh_guard.release();
  if (!old_set.empty()) fs::remove_all(old_set, ec);  // no longer reachable
}

}  // namespace codegen
