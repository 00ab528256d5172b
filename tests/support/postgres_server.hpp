#pragma once
// A private PostgreSQL 15 cluster for tests: initdb in a fresh temporary directory (copied from a
// template made once per machine, which is faster), no TCP (listen_addresses=''), a Unix socket
// in that directory only, `pg_ctl start -w`. Run as the `postgres` user when the test runs as
// root (initdb refuses root), with the directory owned by it. The destructor stops the cluster
// (`pg_ctl stop -m fast`) and deletes the directory, also after a failed test; a watchdog child
// does it if the test process dies without running destructors.
//
// shared_postgres() starts one cluster per test binary, on first use; a gtest Environment stops
// it after the last test. Each test takes a fresh database from create_database().
#include <fcntl.h>
#include <gtest/gtest.h>
#include <libpq-fe.h>
#include <pwd.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace safetymap::test {

inline const std::string kPostgresBinDir = "/usr/lib/postgresql/15/bin";

class PostgresServer {
 public:
  static constexpr int kPort = 5432;  // names the socket file; no TCP port is opened

  /// durable: fsync and full-page writes on, as on a production server (the benchmarks); the
  /// tests leave them off.
  explicit PostgresServer(bool durable = false) : durable_(durable) {
    std::string pattern = (std::filesystem::temp_directory_path() / "safetymap-pg-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    dir_ = pattern;
    try {
      give_to_server_user(dir_);
      copy_template();
      start_watchdog();
      start();
    } catch (...) {
      std::error_code ignored;
      std::filesystem::remove_all(dir_, ignored);
      stop_watchdog();
      throw;
    }
  }

  ~PostgresServer() {
    thaw();
    if (running_)
      run(as_server_user() + bin("pg_ctl") + " -D " + data_dir() + " -m fast -w -s stop");
    std::error_code ignored;
    std::filesystem::remove_all(dir_, ignored);
    stop_watchdog();
  }

  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  /// The directory of the Unix socket (libpq's host).
  const std::string& socket_dir() const { return dir_; }

  /// Stops (mode "fast" or "immediate") and starts the cluster again, for outage tests. A test
  /// cluster skips fsync (a test survives no machine crash) but every commit reaches the WAL
  /// at once (synchronous_commit stays on), so a commit survives `-m immediate`.
  void stop(const std::string& mode = "fast") {
    run_or_throw(
        as_server_user() + bin("pg_ctl") + " -D " + data_dir() + " -m " + mode + " -w -s stop",
        "pg_ctl stop");
    running_ = false;
  }
  void start() {
    run_or_throw(as_server_user() + bin("pg_ctl") + " -D " + data_dir() + " -w -s -l " + dir_ +
                     "/server.log -o \"-c listen_addresses='' -k " + dir_ + " -p " +
                     std::to_string(kPort) +
                     (durable_ ? "" : " -c fsync=off -c full_page_writes=off") + "\" start",
                 "pg_ctl start");
    running_ = true;
  }

  /// Stops the postmaster and every backend (SIGSTOP), as a hung host would: connections stay
  /// open, nothing answers (not even a statement_timeout fires). thaw() resumes them (SIGCONT);
  /// a Freeze guard thaws on destruction, also after a failed assertion.
  void freeze() {
    const pid_t postmaster = postmaster_pid();
    if (::kill(postmaster, SIGSTOP) != 0) throw std::runtime_error("cannot SIGSTOP the postmaster");
    frozen_ = {postmaster};
    for (const pid_t child : children_of(postmaster)) {  // it forks no more while stopped
      if (::kill(child, SIGSTOP) == 0) frozen_.push_back(child);
    }
  }
  void thaw() {
    for (auto it = frozen_.rbegin(); it != frozen_.rend(); ++it) ::kill(*it, SIGCONT);
    frozen_.clear();
  }
  struct Freeze {
    explicit Freeze(PostgresServer& server) : server(server) { server.freeze(); }
    ~Freeze() { server.thaw(); }
    Freeze(const Freeze&) = delete;
    Freeze& operator=(const Freeze&) = delete;
    PostgresServer& server;
  };
  /// How many processes freeze() stopped (the postmaster and its children).
  std::size_t frozen_processes() const { return frozen_.size(); }

  /// A new database, empty or a copy of `from` (CREATE DATABASE ... TEMPLATE template0 or
  /// `from`, STRATEGY FILE_COPY: about half the time of WAL_LOG for a small template; nothing
  /// may be connected to `from`); returns its name.
  std::string create_database(const std::string& from = "template0") {
    static std::atomic<int> counter{0};
    const std::string name = "test_" + std::to_string(getpid()) + "_" + std::to_string(counter++);
    execute("postgres", "CREATE DATABASE " + name + " TEMPLATE " + from + " STRATEGY FILE_COPY");
    return name;
  }

  /// From now on `role` logs in with its password (scram-sha-256); every other login stays
  /// trusted. Returns once the server applies the rule (bounded wait).
  void require_password_for(const std::string& role) {
    const std::string hba = data_dir() + "/pg_hba.conf";
    std::stringstream rules;
    rules << std::ifstream(hba).rdbuf();
    std::ofstream(hba, std::ios::trunc) << "local all " << role << " scram-sha-256\n"
                                        << rules.str();
    execute("postgres", "SELECT pg_reload_conf()");
    const std::string probe = "host=" + dir_ + " port=" + std::to_string(kPort) +
                              " dbname=postgres user=" + role + " password=";
    for (int attempt = 0; attempt < 200; ++attempt) {
      PGconn* conn = PQconnectdb(probe.c_str());
      const bool refused = PQstatus(conn) != CONNECTION_OK;
      PQfinish(conn);
      if (refused) return;
      usleep(50 * 1000);
    }
    throw std::runtime_error("the server did not apply the password rule for " + role);
  }

  /// A keyword DSN and a URI naming the database over the socket.
  std::string dsn(const std::string& database) const {
    return "host=" + dir_ + " port=" + std::to_string(kPort) + " dbname=" + database +
           " user=postgres";
  }
  std::string uri(const std::string& database) const {
    return "postgresql:///" + database + "?host=" + dir_ + "&port=" + std::to_string(kPort) +
           "&user=postgres";
  }

  /// Runs SQL on a database outside any store, as an external tool (or bit rot) would.
  void execute(const std::string& database, const std::string& sql) const {
    Connection connection(dsn(database));
    PGresult* result = PQexec(connection.get(), sql.c_str());
    const ExecStatusType status = PQresultStatus(result);
    const std::string error = PQresultErrorMessage(result);
    PQclear(result);
    if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
      throw std::runtime_error("test SQL failed: " + sql + ": " + error);
    }
  }
  std::int64_t query_int(const std::string& database, const std::string& sql) const {
    Connection connection(dsn(database));
    PGresult* result = PQexec(connection.get(), sql.c_str());
    const bool ok = PQresultStatus(result) == PGRES_TUPLES_OK && PQntuples(result) == 1;
    const std::string value = ok ? PQgetvalue(result, 0, 0) : PQresultErrorMessage(result);
    PQclear(result);
    if (!ok) throw std::runtime_error("test query failed: " + sql + ": " + value);
    return std::stoll(value);
  }

 private:
  struct Connection {
    explicit Connection(const std::string& dsn) : conn(PQconnectdb(dsn.c_str())) {
      if (PQstatus(conn) != CONNECTION_OK) {
        const std::string error = PQerrorMessage(conn);
        PQfinish(conn);
        throw std::runtime_error("test connection to " + dsn + " failed: " + error);
      }
    }
    ~Connection() { PQfinish(conn); }
    PGconn* get() const { return conn; }
    PGconn* conn;
  };

  static std::string bin(const std::string& name) { return kPostgresBinDir + "/" + name; }

  // The first line of postmaster.pid.
  pid_t postmaster_pid() const {
    std::ifstream file(data_dir() + "/postmaster.pid");
    long pid = 0;
    if (!(file >> pid) || pid <= 0) throw std::runtime_error("no postmaster.pid in " + data_dir());
    return static_cast<pid_t>(pid);
  }
  // Every process whose parent is `parent` (field 4 of /proc/PID/stat, after the name).
  static std::vector<pid_t> children_of(pid_t parent) {
    std::vector<pid_t> children;
    for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
      const std::string name = entry.path().filename().string();
      if (name.find_first_not_of("0123456789") != std::string::npos) continue;
      std::ifstream stat(entry.path() / "stat");
      std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
      const std::size_t name_end = text.rfind(')');
      if (name_end == std::string::npos) continue;
      std::istringstream fields(text.substr(name_end + 1));
      std::string state;
      long ppid = 0;
      if (fields >> state >> ppid && ppid == parent) children.push_back(std::stoi(name));
    }
    return children;
  }
  static std::string as_server_user() { return getuid() == 0 ? "runuser -u postgres -- " : ""; }
  std::string data_dir() const { return dir_ + "/data"; }

  static int run(const std::string& command) { return std::system(command.c_str()); }
  void run_or_throw(const std::string& command, const std::string& what) const {
    const int status = run(command + " >>" + dir_ + "/commands.log 2>&1");
    if (status != 0) {
      std::ifstream log(dir_ + "/commands.log"), server_log(dir_ + "/server.log");
      std::stringstream text;
      text << log.rdbuf() << server_log.rdbuf();
      throw std::runtime_error(what + " failed (status " + std::to_string(status) +
                               "): " + command + "\n" + text.str());
    }
  }

  static void give_to_server_user(const std::string& path) {
    if (getuid() != 0) return;
    const passwd* user = getpwnam("postgres");
    if (user == nullptr) throw std::runtime_error("no user 'postgres' (install postgresql-15)");
    if (chown(path.c_str(), user->pw_uid, user->pw_gid) != 0) {
      throw std::runtime_error("cannot chown " + path + " to postgres");
    }
  }

  // initdb takes about a second; its result is kept once per machine and user as a template
  // (made in a private directory, then renamed into place atomically) and copied.
  void copy_template() const {
    const std::string owner = getuid() == 0 ? "postgres" : std::to_string(getuid());
    const std::string template_dir =
        (std::filesystem::temp_directory_path() / ("safetymap-pg15-template-" + owner)).string();
    if (!std::filesystem::exists(template_dir + "/PG_VERSION")) {
      const std::string fresh = dir_ + "/initdb";
      run_or_throw(as_server_user() + bin("initdb") + " -D " + fresh +
                       " -U postgres -A trust -E UTF8 --locale=C --no-sync",
                   "initdb");
      std::error_code ignored;  // another test process may have been first: keep its template
      std::filesystem::rename(fresh, template_dir, ignored);
      std::filesystem::remove_all(fresh, ignored);
    }
    run_or_throw(as_server_user() + "cp -a " + template_dir + " " + data_dir(),
                 "copy the cluster template");
  }

  // A test process that dies without its destructors (a crash, a sanitizer's halt, SIGKILL) must
  // not leave the cluster running: a child waits for the end of a pipe that only this process
  // holds open (close-on-exec, so safetymapd and the CLI do not inherit it) and then stops the
  // cluster and deletes its directory if they are still there.
  void start_watchdog() {
    const std::string cleanup = "test -d " + data_dir() + " || exit 0; " + as_server_user() +
                                bin("pg_ctl") + " -D " + data_dir() +
                                " -m immediate -w -s stop >/dev/null 2>&1; rm -rf " + dir_;
    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe2 failed");
    watchdog_ = fork();
    if (watchdog_ == 0) {  // only async-signal-safe calls until exec
      close(fds[1]);
      char byte;
      while (read(fds[0], &byte, 1) != 0) {
      }
      execl("/bin/sh", "sh", "-c", cleanup.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    close(fds[0]);
    if (watchdog_ < 0) {
      close(fds[1]);
      throw std::runtime_error("fork failed");
    }
    watchdog_pipe_ = fds[1];
  }
  void stop_watchdog() {
    if (watchdog_pipe_ >= 0) close(watchdog_pipe_);
    if (watchdog_ > 0) waitpid(watchdog_, nullptr, 0);  // finds the directory gone and exits
    watchdog_pipe_ = -1;
    watchdog_ = -1;
  }

  bool durable_ = false;
  std::vector<pid_t> frozen_;  // stopped by freeze(), postmaster first
  std::string dir_;
  bool running_ = false;
  pid_t watchdog_ = -1;
  int watchdog_pipe_ = -1;
};

/// The cluster of this test binary, started on first use.
inline std::unique_ptr<PostgresServer>& shared_postgres_slot() {
  static std::unique_ptr<PostgresServer> server;
  return server;
}

inline PostgresServer& shared_postgres() {
  std::unique_ptr<PostgresServer>& server = shared_postgres_slot();
  if (!server) server = std::make_unique<PostgresServer>();
  return *server;
}

/// Stops the shared cluster after the last test of the binary.
class PostgresEnvironment : public ::testing::Environment {
 public:
  void TearDown() override { shared_postgres_slot().reset(); }
};

inline ::testing::Environment* const kPostgresEnvironment =
    ::testing::AddGlobalTestEnvironment(new PostgresEnvironment);

}  // namespace safetymap::test
