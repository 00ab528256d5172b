#!/usr/bin/python3
"""Static checks of deploy/ against the source tree and a build (no container engine needed).

    deploy_check.py --source DIR --build DIR            check; exit 1 listing every problem
    deploy_check.py --source DIR --build DIR --mutants  break copies of the files one way at a
                                                        time; each break must be reported

Checked: every file parses; every binary, flag, config key, port and path named exists in the
build or the source tree and agrees between files; the runtime image installs exactly the Debian
packages that hold the libraries the binaries load; the Dockerfile runs the README's install
script; the Kubernetes securityContext and the systemd hardening are in place.
"""
import argparse
import fnmatch
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse

import yaml

PORT = 50051
HEALTH_SERVICE = "safetymap.v1.SafetyMap"
# Environment variables that would hold a database password in the clear.
PASSWORD_VARIABLES = ("PGPASSWORD", "POSTGRES_PASSWORD")
# Packages of debian:bookworm-slim that hold libraries the binaries load (present in the image).
SLIM_BASE = {"libc6", "libgcc-s1", "libstdc++6", "zlib1g", "libzstd1", "liblzma5", "libbz2-1.0",
             "libcrypt1", "libselinux1", "libpcre2-8-0", "libsystemd0", "libgcrypt20",
             "libgpg-error0", "liblz4-1", "libcap2"}
DOCKER_INSTRUCTIONS = {"FROM", "RUN", "CMD", "LABEL", "EXPOSE", "ENV", "ADD", "COPY", "ENTRYPOINT",
                       "VOLUME", "USER", "WORKDIR", "ARG", "ONBUILD", "STOPSIGNAL", "HEALTHCHECK",
                       "SHELL"}
SYSTEMD_KEYS = {
    "Unit": {"Description", "Documentation", "After", "Wants", "Requires", "Before"},
    "Service": {"Type", "ExecStart", "Environment", "KillSignal", "TimeoutStopSec", "Restart",
                "RestartSec", "DynamicUser", "User", "Group", "StateDirectory",
                "StateDirectoryMode", "WorkingDirectory", "UMask", "NoNewPrivileges",
                "CapabilityBoundingSet", "AmbientCapabilities", "ProtectSystem", "ProtectHome",
                "PrivateTmp", "PrivateDevices", "PrivateUsers", "ProtectHostname", "ProtectClock",
                "ProtectKernelTunables", "ProtectKernelModules", "ProtectKernelLogs",
                "ProtectControlGroups", "ProtectProc", "ProcSubset", "RestrictAddressFamilies",
                "RestrictNamespaces", "RestrictRealtime", "RestrictSUIDSGID", "LockPersonality",
                "MemoryDenyWriteExecute", "RemoveIPC", "SystemCallArchitectures",
                "SystemCallFilter", "SystemCallErrorNumber", "LimitNOFILE", "MemoryMax",
                "TasksMax"},
    "Install": {"WantedBy"},
}
SYSTEMD_HARDENING = {"NoNewPrivileges": "yes", "ProtectSystem": "strict", "ProtectHome": "yes",
                     "PrivateTmp": "yes", "PrivateDevices": "yes", "CapabilityBoundingSet": "",
                     "RestrictSUIDSGID": "yes", "MemoryDenyWriteExecute": "yes",
                     "SystemCallArchitectures": "native"}


# The build does not change between mutants: its answers are asked once per process.
_HELP, _CONFIG, _LIBRARIES = {}, {}, {}


class Checker:
    def __init__(self, source, build):
        self.source = source
        self.build = build
        self.errors = []
        self.ports = []  # (where, port)
        self.help_cache = _HELP

    def error(self, where, message):
        self.errors.append(f"{where}: {message}")

    def path(self, *parts):
        return os.path.join(self.source, *parts)

    def read(self, *parts):
        with open(self.path(*parts), encoding="utf-8") as f:
            return f.read()

    def daemon_reports_health_of_service(self):
        """server/daemon.cpp sets the health of HEALTH_SERVICE: by that name, or by the generated
        name of the proto's SafetyMap service when the proto's package makes it HEALTH_SERVICE."""
        daemon = self.read("server", "daemon.cpp")
        if HEALTH_SERVICE in daemon:
            return True
        proto = self.read("proto", "safetymap", "v1", "safetymap.proto")
        package = re.search(r"^package\s+([\w.]+)\s*;", proto, re.M)
        service = re.search(r"^service\s+SafetyMap\s*\{", proto, re.M)
        return (package is not None and service is not None
                and f"{package.group(1)}.SafetyMap" == HEALTH_SERVICE
                and "SafetyMap::service_full_name()" in daemon)

    def port(self, where, value):
        try:
            self.ports.append((where, int(value)))
        except (TypeError, ValueError):
            self.error(where, f"port '{value}' is not a number")

    def address_port(self, where, address):
        host, _, port = str(address).rpartition(":")
        if not host:
            self.error(where, f"address '{address}' must be HOST:PORT")
            return None
        self.port(where, port)
        return host

    # ---- binaries and flags (from the build's --help) ------------------------------------------

    def binary(self, name):
        return {"safetymapd": os.path.join(self.build, "server", "safetymapd"),
                "safetymap": os.path.join(self.build, "cli", "safetymap")}.get(name)

    def flags_of(self, argv_prefix):
        key = tuple(argv_prefix)
        if key not in self.help_cache:
            run = subprocess.run(list(argv_prefix) + ["--help"], capture_output=True, text=True,
                                 timeout=30)
            flags = {}
            for m in re.finditer(r"^  --([a-z0-9-]+)( VALUE)?", run.stdout, re.M):
                flags[m.group(1)] = bool(m.group(2))
            self.help_cache[key] = (run.returncode, flags)
        return self.help_cache[key]

    def command(self, where, argv):
        """Checks one command line of safetymapd or safetymap; returns {flag: value}."""
        if not argv:
            self.error(where, "empty command")
            return {}
        name = os.path.basename(argv[0])
        exe = self.binary(name)
        if exe is None:
            self.error(where, f"command '{argv[0]}' is neither safetymapd nor safetymap")
            return {}
        if not os.access(exe, os.X_OK):
            self.error(where, f"{name} is not built at {exe}")
            return {}
        prefix, rest = [exe], argv[1:]
        if name == "safetymap":
            if not rest or rest[0].startswith("-"):
                self.error(where, "safetymap needs a command")
                return {}
            prefix, rest = [exe, rest[0]], rest[1:]
        code, flags = self.flags_of(prefix)
        if name == "safetymapd":
            flags = dict(flags, config=True)
        if code != 0 or not flags:
            self.error(where, f"'{' '.join(argv[:len(prefix)])}' is not a command of {name}")
            return {}
        values = {}
        i = 0
        while i < len(rest):
            arg = rest[i]
            if not arg.startswith("--"):
                self.error(where, f"unexpected argument '{arg}' for {name}")
                i += 1
                continue
            flag, eq, value = arg[2:].partition("=")
            if flag not in flags:
                self.error(where, f"unknown flag --{flag} for {' '.join(argv[:len(prefix)])}")
                i += 1
                continue
            if flags[flag] and not eq:
                if i + 1 >= len(rest):
                    self.error(where, f"--{flag} needs a value")
                    break
                value = rest[i + 1]
                i += 1
            values[flag] = value
            i += 1
        if "server" in values:
            self.address_port(where + " --server", values["server"])
        return values

    # ---- config files: the real safetymapd must accept them ------------------------------------

    def config(self, where, text):
        try:
            config = json.loads(text)
        except json.JSONDecodeError as e:
            self.error(where, f"JSON does not parse: {e}")
            return {}
        if not isinstance(config, dict):
            self.error(where, "config must be a JSON object")
            return {}
        if "listen" in config:
            self.address_port(where + " listen", config["listen"])
        if text not in _CONFIG:
            _CONFIG[text] = self.start_server(text)
        if _CONFIG[text]:
            self.error(where, _CONFIG[text])
        return config

    def start_server(self, text):
        """Starts safetymapd with this config on a temporary db and a free port: '' or the error."""
        exe = self.binary("safetymapd")
        if not os.access(exe, os.X_OK):
            return f"safetymapd is not built at {exe}"
        with tempfile.TemporaryDirectory() as tmp:
            config_file = os.path.join(tmp, "config.json")
            with open(config_file, "w", encoding="utf-8") as f:
                f.write(text)
            port_file = os.path.join(tmp, "port")
            # The file's keys and values as safetymapd parses them; only the place is local.
            argv = [exe, "--config", config_file, "--db", os.path.join(tmp, "check.db"),
                    "--listen", "127.0.0.1:0", "--port-file", port_file, "--no-shipped-robots"]
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    text=True)
            deadline = time.monotonic() + 30
            while proc.poll() is None and not os.path.exists(port_file) and time.monotonic() < deadline:
                time.sleep(0.05)
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                _, stderr = proc.communicate(timeout=60)
                if not os.path.exists(port_file):
                    return "safetymapd did not start listening within 30 s: " + stderr
                return ""
            return "safetymapd rejects the config: " + proc.stderr.read().strip()

    # ---- Dockerfile -----------------------------------------------------------------------------

    def dockerfile(self):
        where = "deploy/Dockerfile"
        lines, current = [], ""
        for raw in self.read("deploy", "Dockerfile").splitlines():
            stripped = raw.strip()
            if not current and (not stripped or stripped.startswith("#")):
                continue
            if stripped.startswith("#"):
                continue
            current += " " + stripped.rstrip("\\").strip() if current else stripped.rstrip("\\").strip()
            if not stripped.endswith("\\"):
                lines.append(current)
                current = ""
        if current:
            self.error(where, "ends inside a line continuation")
        stages, stage = {}, None
        for line in lines:
            keyword, _, args = line.partition(" ")
            if keyword.upper() not in DOCKER_INSTRUCTIONS or keyword != keyword.upper():
                self.error(where, f"unknown instruction '{keyword}'")
                continue
            if keyword == "FROM":
                m = re.fullmatch(r"(\S+)(?: AS (\S+))?", args.strip())
                if not m:
                    self.error(where, f"FROM '{args}' does not parse")
                    continue
                stage = {"image": m.group(1), "items": []}
                stages[m.group(2) or str(len(stages))] = stage
                continue
            if stage is None:
                self.error(where, f"{keyword} before FROM")
                continue
            stage["items"].append((keyword, args.strip()))
        return stages

    def exec_form(self, where, text):
        try:
            argv = json.loads(text)
        except json.JSONDecodeError:
            self.error(where, f"'{text}' is not the JSON exec form")
            return []
        if not isinstance(argv, list) or not all(isinstance(a, str) for a in argv):
            self.error(where, f"'{text}' is not a list of strings")
            return []
        return argv

    def check_dockerfile(self, readme_install):
        where = "deploy/Dockerfile"
        stages = self.dockerfile()
        image = {"copies": {}, "env": {}, "volumes": [], "user": None, "entrypoint": [], "cmd": []}
        if list(stages) != ["build", "runtime"]:
            self.error(where, f"stages {list(stages)}: want 'build' then 'runtime'")
            return image
        build, runtime = stages["build"], stages["runtime"]
        if build["image"] != "debian:bookworm":
            self.error(where, f"build stage FROM {build['image']}: want debian:bookworm")
        if runtime["image"] != "debian:bookworm-slim":
            self.error(where, f"runtime stage FROM {runtime['image']}: want debian:bookworm-slim")

        ignore = self.dockerignore()
        workdir = "/"
        build_copies = {}
        runs_install = False
        for keyword, args in build["items"]:
            if keyword == "WORKDIR":
                workdir = args
            elif keyword == "COPY":
                *sources, dest = shlex.split(args)
                for s in sources:
                    self.copy_source(where, s, ignore)
                if len(sources) == 1 and sources[0] != ".":
                    build_copies[os.path.normpath(os.path.join(workdir, dest))] = sources[0]
            elif keyword == "RUN":
                first = args.split("&&")[0].strip()
                if first == readme_install:
                    runs_install = True
                    script = shlex.split(first)[1]
                    target = os.path.normpath(os.path.join(workdir, script))
                    if build_copies.get(target) != script:
                        self.error(where, f"'{first}' runs {target}, which no COPY puts there")
                if "cmake" in args:
                    self.cmake_options(where, args)
        if not runs_install:
            self.error(where, f"the build stage never RUNs the README's install script "
                              f"'{readme_install}'")

        packages = []
        for keyword, args in runtime["items"]:
            if keyword == "RUN":
                for m in re.finditer(r"apt-get install ([^&]*)", args):
                    packages += [p for p in m.group(1).split() if not p.startswith("-")]
            elif keyword == "COPY":
                words = shlex.split(args)
                from_stage = None
                if words[0].startswith("--from="):
                    from_stage = words.pop(0)[len("--from="):]
                *sources, dest = words
                for s in sources:
                    if from_stage is None:
                        self.copy_source(where, s, ignore)
                        image["copies"][dest.rstrip("/")] = s.rstrip("/")
                    elif from_stage != "build":
                        self.error(where, f"COPY --from={from_stage}: no such stage")
                    else:
                        self.build_output(where, s, build)
                        image["copies"][dest] = s
            elif keyword == "ENV":
                name, _, value = args.partition("=")
                image["env"][name] = value
            elif keyword == "VOLUME":
                image["volumes"] += self.exec_form(where + " VOLUME", args)
            elif keyword == "USER":
                image["user"] = args
            elif keyword == "EXPOSE":
                for p in args.split():
                    self.port(where + " EXPOSE", p.split("/")[0])
            elif keyword == "HEALTHCHECK":
                m = re.search(r"\bCMD (\[.*\])$", args)
                if not m:
                    self.error(where, "HEALTHCHECK needs CMD in exec form")
                    continue
                argv = self.exec_form(where + " HEALTHCHECK", m.group(1))
                if argv[:2] != ["safetymap", "health"]:
                    self.error(where, f"HEALTHCHECK command {argv[:2]}: want 'safetymap health' "
                                      "(grpc.health.v1)")
                self.command(where + " HEALTHCHECK", argv)
            elif keyword == "ENTRYPOINT":
                image["entrypoint"] = self.exec_form(where + " ENTRYPOINT", args)
            elif keyword == "CMD":
                image["cmd"] = self.exec_form(where + " CMD", args)
        self.runtime_packages(where, packages)
        self.image_paths(where, image)
        return image

    def dockerignore(self):
        where = "deploy/Dockerfile.dockerignore"
        patterns = []
        for line in self.read("deploy", "Dockerfile.dockerignore").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                patterns.append(line.rstrip("/"))
        if not patterns:
            self.error(where, "no patterns")
        for needed in ("build", ".git"):
            if needed not in patterns:
                self.error(where, f"'{needed}' is not excluded from the build context")
        return patterns

    def copy_source(self, where, source, ignore):
        if source == ".":
            return
        if not os.path.exists(self.path(source)):
            self.error(where, f"COPY source '{source}' does not exist in the source tree")
        for pattern in ignore:
            if fnmatch.fnmatch(source.rstrip("/"), pattern.lstrip("*/")):
                self.error(where, f"COPY source '{source}' is excluded by the .dockerignore "
                                  f"pattern '{pattern}'")

    def build_output(self, where, source, build_stage):
        m = re.fullmatch(r"/src/build/(.+)", source)
        if not m:
            self.error(where, f"COPY --from=build '{source}': not under /src/build")
            return
        if not os.path.exists(os.path.join(self.build, m.group(1))):
            self.error(where, f"COPY --from=build '{source}': the build has no {m.group(1)}")
            return
        target = os.path.basename(m.group(1))
        built = " ".join(a for k, a in build_stage["items"] if k == "RUN")
        if not re.search(rf"--target [^&]*\b{re.escape(target)}\b", built):
            self.error(where, f"COPY --from=build '{source}': the build stage does not build "
                              f"target {target}")

    def cmake_options(self, where, run):
        cache = os.path.join(self.build, "CMakeCache.txt")
        with open(cache, encoding="utf-8") as f:
            known = {line.split(":")[0] for line in f if re.match(r"^[A-Za-z_]+:", line)}
        for name, value in re.findall(r"-D([A-Za-z_]+)=(\S+)", run):
            if name not in known:
                self.error(where, f"cmake option -D{name} is not an option of this project")
            if name in ("SAFETYMAP_BUILD_TESTS", "SAFETYMAP_BUILD_BENCH") and value != "OFF":
                self.error(where, f"-D{name}={value}: the image builds without tests and benches")
        for name in ("SAFETYMAP_BUILD_TESTS", "SAFETYMAP_BUILD_BENCH"):
            if f"-D{name}=OFF" not in run:
                self.error(where, f"the build stage must set -D{name}=OFF")

    def libraries(self, name):
        """{library path: Debian package or None} of what the binary loads (ldd, dpkg -S)."""
        exe = self.binary(name)
        if exe not in _LIBRARIES:
            ldd = subprocess.run(["ldd", exe], capture_output=True, text=True, check=True).stdout
            candidates = {}
            for lib in re.findall(r"=> (/\S+)", ldd):
                real = os.path.realpath(lib)
                # Merged /usr: dpkg knows each file under one of /lib and /usr/lib.
                candidates[lib] = {lib, real, re.sub(r"^/usr/", "/", real), "/usr" + lib}
            paths = sorted(set().union(*candidates.values())) if candidates else []
            search = subprocess.run(["dpkg", "-S"] + paths, capture_output=True, text=True)
            owner = {}
            for line in search.stdout.splitlines():
                package, _, path = line.partition(": ")
                owner[path.strip()] = package.split(":")[0].strip()
            _LIBRARIES[exe] = {lib: next((owner[c] for c in sorted(c_set) if c in owner), None)
                               for lib, c_set in candidates.items()}
        return _LIBRARIES[exe]

    def runtime_packages(self, where, packages):
        needed = {}
        for name in ("safetymapd", "safetymap"):
            if not os.access(self.binary(name), os.X_OK):
                self.error(where, f"{name} is not built at {self.binary(name)}")
                continue
            for lib, package in self.libraries(name).items():
                if package is None:
                    self.error(where, f"{name} loads {lib}, which no Debian package holds")
                    continue
                needed.setdefault(package, set()).add(os.path.basename(lib))
        for package, libs in sorted(needed.items()):
            if package not in packages and package not in SLIM_BASE:
                self.error(where, f"runtime stage does not install {package} "
                                  f"({', '.join(sorted(libs))})")
        for package in packages:
            if package not in needed:
                self.error(where, f"runtime stage installs {package}, which holds no library "
                                  "the binaries load")

    def image_paths(self, where, image):
        robots = image["env"].get("SAFETYMAP_ROBOTS_DIR")
        if robots is None:
            self.error(where, "ENV SAFETYMAP_ROBOTS_DIR is not set")
        elif image["copies"].get(robots.rstrip("/")) != "robots":
            self.error(where, f"SAFETYMAP_ROBOTS_DIR={robots} is not where COPY puts robots/")
        if "SAFETYMAP_ROBOTS_DIR" not in self.read("engine", "robot_source.cpp"):
            self.error(where, "engine/robot_source.cpp does not read SAFETYMAP_ROBOTS_DIR")
        user = image["user"] or "root"
        uid = user.split(":")[0]
        if not uid.isdigit() or uid == "0":
            self.error(where, f"USER {user}: want a numeric non-root uid (runAsNonRoot needs it)")
        if image["volumes"] != ["/data"]:
            self.error(where, f"VOLUME {image['volumes']}: want ['/data']")
        argv = image["entrypoint"] + image["cmd"]
        if image["entrypoint"] != ["safetymapd"]:
            self.error(where, f"ENTRYPOINT {image['entrypoint']}: want ['safetymapd']")
        if "safetymapd" not in [os.path.basename(d) for d in image["copies"]]:
            self.error(where, "safetymapd is not copied into the runtime image")
        values = self.command(where + " ENTRYPOINT/CMD", argv)
        config_path = values.get("config")
        source = image["copies"].get(config_path)
        if config_path is None or source is None:
            self.error(where, f"--config {config_path} is not a file the image copies")
            return
        config = self.config(where + f" ({source})", self.read(source))
        self.db_on_volume(where + f" ({source})", config, "/data")
        image["config_path"] = config_path

    def db_on_volume(self, where, config, volume):
        db = config.get("db", "")
        if os.path.dirname(db) != volume:
            self.error(where, f"db '{db}' is not on the volume {volume}")
        host = str(config.get("listen", "")).rpartition(":")[0]
        if host != "0.0.0.0":
            self.error(where, f"listen host '{host}': a container must listen on 0.0.0.0")

    # ---- compose --------------------------------------------------------------------------------

    def compose_builds_image(self, where, server):
        build = server.get("build") or {}
        if build.get("dockerfile") != "deploy/Dockerfile" or \
                os.path.normpath(os.path.join(self.source, "deploy", build.get("context", ""))) != \
                os.path.normpath(self.source):
            self.error(where, "safetymapd must build deploy/Dockerfile with the repository root "
                              "as context")

    def compose_health(self, where, server):
        test = (server.get("healthcheck") or {}).get("test", [])
        if test[:3] != ["CMD", "safetymap", "health"]:
            self.error(where, "safetymapd healthcheck must run 'safetymap health'")
        self.command(where + " healthcheck", test[1:])

    def compose_one_shot(self, where, services, servers):
        """The one service besides `servers`: a one-shot CLI container that waits for safetymapd
        to be healthy. Returns (name, its shell steps split into words), or None."""
        one_shots = [(n, s) for n, s in services.items() if n not in servers]
        if len(one_shots) != 1:
            self.error(where, f"want exactly one one-shot CLI service besides {', '.join(servers)}")
            return None
        name, cli = one_shots[0]
        if ((cli.get("depends_on") or {}).get("safetymapd") or {}).get("condition") != \
                "service_healthy":
            self.error(where, f"{name} must depend on safetymapd being healthy")
        if cli.get("restart") != "no":
            self.error(where, f"{name} is one-shot: restart must be \"no\"")
        script = " ".join(cli.get("command", []))
        return name, [shlex.split(step) for step in script.split("&&")]

    def check_compose(self, image):
        where = "deploy/compose.yaml"
        try:
            doc = yaml.safe_load(self.read("deploy", "compose.yaml"))
        except yaml.YAMLError as e:
            self.error(where, f"YAML does not parse: {e}")
            return
        services = (doc or {}).get("services") or {}
        server = services.get("safetymapd")
        if not server:
            self.error(where, "no service 'safetymapd'")
            return
        self.compose_builds_image(where, server)
        self.command(where + " safetymapd.command", ["safetymapd"] + list(server.get("command", [])))
        if server.get("command", [None, None])[1] != image.get("config_path"):
            self.error(where, "safetymapd.command --config is not the image's config file")
        for mapping in server.get("ports", []):
            self.port(where + " ports", str(mapping).split(":")[-1])
        targets = [str(v).split(":")[1] for v in server.get("volumes", [])]
        if targets != ["/data"]:
            self.error(where, f"safetymapd volumes {targets}: want the image's /data")
        self.compose_health(where, server)
        one_shot = self.compose_one_shot(where, services, ("safetymapd",))
        if one_shot is None:
            return
        name, steps = one_shot
        if [s[1] if len(s) > 1 else None for s in steps] != ["register", "build-map"]:
            self.error(where, f"{name} must run 'safetymap register' then 'safetymap build-map'")
        robots = "/opt/safetymap/robots"
        for step in steps:
            values = self.command(f"{where} {name}", step)
            if values.get("server", "").rpartition(":")[0] not in ("safetymapd", ""):
                self.error(where, f"{name} --server must name the safetymapd service")
            urdf = values.get("urdf")
            if urdf is not None:
                if not urdf.startswith(robots + "/") or \
                        not os.path.isfile(self.path("robots", urdf[len(robots) + 1:])):
                    self.error(where, f"{name} --urdf {urdf} is not a robot the image ships")

    # ---- PostgreSQL replicas: DSNs and passwords ------------------------------------------------

    def dsn_fields(self, where, dsn):
        """The libpq fields of a DSN (a URI or a keyword string) as safetymapd's --db takes it."""
        dsn = str(dsn)
        if re.match(r"postgres(ql)?://", dsn):
            parts = urllib.parse.urlsplit(dsn)
            try:
                port = parts.port
            except ValueError:
                self.error(where, f"DSN '{dsn}': the port is not a number")
                port = None
            fields = {"host": parts.hostname, "port": port, "user": parts.username,
                      "dbname": parts.path.lstrip("/") or None}
            if parts.password is not None:
                fields["password"] = parts.password
            fields.update(urllib.parse.parse_qsl(parts.query))
        elif re.match(r"\s*[a-z_]+\s*=", dsn):
            fields = {k: v.strip("'") for k, v in
                      re.findall(r"([a-z_]+)\s*=\s*('(?:[^'\\]|\\.)*'|\S+)", dsn)}
        else:
            self.error(where, f"--db '{dsn}' is not a PostgreSQL DSN (postgresql://... or "
                              "keyword=value)")
            return {}
        if "password" in fields:
            self.error(where, "the DSN holds a password: it shows in the command line; use "
                              "--db-password-file")
        if fields.get("port") is not None:
            fields["port"] = int(fields["port"]) if str(fields["port"]).isdigit() else None
        return fields

    def no_password_literal(self, where, words):
        """No word of a command line (or environment value) carries a password."""
        for word in words:
            word = str(word)
            if re.search(r"(?i)\bpassword\s*=", word) or \
                    re.search(r"://[^/@\s:]+:[^/@\s]*@", word):
                self.error(where, f"a password in a command line: '{word}' (use "
                                  "--db-password-file)")

    def no_password_variables(self, where, env):
        for name in PASSWORD_VARIABLES:
            if name in env:
                self.error(where, f"environment {name}: a password literal (use a file: "
                                  f"{name}_FILE, --db-password-file)")

    # ---- compose: replicas with PostgreSQL ------------------------------------------------------

    @staticmethod
    def compose_env(service):
        env = service.get("environment") or {}
        if isinstance(env, list):
            env = dict(e.partition("=")[::2] for e in env)
        return {k: str(v) for k, v in env.items()}

    @staticmethod
    def compose_secret_paths(service):
        """{secret name: path in the container} of a compose service."""
        paths = {}
        for s in service.get("secrets") or []:
            name = s if isinstance(s, str) else s.get("source")
            target = name if isinstance(s, str) else s.get("target", name)
            paths[name] = target if str(target).startswith("/") else f"/run/secrets/{target}"
        return paths

    def check_compose_replicas(self, image):
        where = "deploy/compose.replicas.yaml"
        try:
            doc = yaml.safe_load(self.read("deploy", "compose.replicas.yaml"))
        except yaml.YAMLError as e:
            self.error(where, f"YAML does not parse: {e}")
            return
        services = (doc or {}).get("services") or {}
        secrets = (doc or {}).get("secrets") or {}
        db, server = services.get("postgres"), services.get("safetymapd")
        if not db or not server:
            self.error(where, "want the services 'postgres' and 'safetymapd'")
            return
        for name, secret in secrets.items():
            source = (secret or {}).get("file")
            if source is None or not re.fullmatch(r"\$\{[A-Z_][A-Z0-9_]*:\?[^}]+\}", source):
                self.error(where, f"secret {name}: want file: ${{VARIABLE:?message}}, a file "
                                  f"outside the tree that the operator names, not '{source}'")

        # PostgreSQL
        if not re.fullmatch(r"postgres:15(-[a-z]+)?", str(db.get("image"))):
            self.error(where, f"postgres image '{db.get('image')}': want postgres:15")
        env = self.compose_env(db)
        self.no_password_variables(where + " postgres", env)
        db_secrets = self.compose_secret_paths(db)
        password_file = env.get("POSTGRES_PASSWORD_FILE")
        db_secret = next((n for n, p in db_secrets.items() if p == password_file), None)
        if db_secret is None or db_secret not in secrets:
            self.error(where, f"postgres POSTGRES_PASSWORD_FILE '{password_file}' is not a "
                              "secret of the file")
        user = env.get("POSTGRES_USER", "postgres")
        dbname = env.get("POSTGRES_DB", user)
        test = (db.get("healthcheck") or {}).get("test", [])
        if test[:2] != ["CMD", "pg_isready"]:
            self.error(where, "postgres healthcheck must run pg_isready")
        elif "--host" not in test[:-1] or test[test.index("--host") + 1].startswith("/"):
            self.error(where, "postgres healthcheck must ask over TCP (--host 127.0.0.1): the "
                              "image's setup server listens on its socket only")
        data = [str(v) for v in db.get("volumes", [])
                if str(v).endswith(":/var/lib/postgresql/data")]
        if len(data) != 1 or data[0].split(":")[0] not in ((doc or {}).get("volumes") or {}):
            self.error(where, "postgres needs a named volume at /var/lib/postgresql/data")

        # the replicas
        self.compose_builds_image(where, server)
        if (server.get("deploy") or {}).get("replicas") != 3:
            self.error(where, f"safetymapd deploy.replicas "
                              f"{(server.get('deploy') or {}).get('replicas')}: want 3 replicas")
        command = list(server.get("command", []))
        values = self.command(where + " safetymapd.command", ["safetymapd"] + command)
        self.no_password_literal(where + " safetymapd.command", command)
        self.no_password_variables(where + " safetymapd", self.compose_env(server))
        if values.get("config") != image.get("config_path"):
            self.error(where, "safetymapd.command --config is not the image's config file")
        fields = self.dsn_fields(where + " safetymapd --db", values.get("db", ""))
        expected = {"host": "postgres", "port": 5432, "user": user, "dbname": dbname}
        for key, want in expected.items():
            if fields and fields.get(key, want if key == "port" else None) != want:
                self.error(where, f"safetymapd --db {key} '{fields.get(key)}' is not the "
                                  f"postgres service's '{want}'")
        server_secrets = self.compose_secret_paths(server)
        if "db-password-file" not in values:
            self.error(where, "safetymapd needs --db-password-file (the password is no DSN's)")
        elif db_secret is None or server_secrets.get(db_secret) != values["db-password-file"]:
            self.error(where, f"safetymapd --db-password-file {values['db-password-file']} is not "
                              f"the secret PostgreSQL's password comes from ({db_secret})")
        if ((server.get("depends_on") or {}).get("postgres") or {}).get("condition") != \
                "service_healthy":
            self.error(where, "safetymapd must depend on postgres being healthy")
        for mapping in server.get("ports", []):
            host_ip, _, rest = str(mapping).partition(":")
            host_port, _, container_port = rest.rpartition(":")
            self.port(where + " ports", container_port)
            if host_ip != "127.0.0.1" or host_port:
                self.error(where, f"safetymapd ports '{mapping}': want '127.0.0.1::PORT' (three "
                                  "replicas cannot share one host port)")
        self.compose_health(where, server)

        # the one-shot client: one name for every replica
        one_shot = self.compose_one_shot(where, services, ("postgres", "safetymapd"))
        if one_shot is None:
            return
        name, steps = one_shot
        for step in steps:
            self.no_password_literal(f"{where} {name}", step)
            values = self.command(f"{where} {name}", step)
            if values.get("server", "").rpartition(":")[0] != "dns:///safetymapd":
                self.error(where, f"{name} --server '{values.get('server')}' must reach every "
                                  "replica (dns:///safetymapd:PORT)")

    # ---- Kubernetes -----------------------------------------------------------------------------

    def container_security(self, where, pod, container, uid):
        """The pod's and the container's securityContext together: non-root as `uid`, read-only
        root file system, no privilege escalation, no capabilities, the runtime's seccomp."""
        security = dict(pod.get("securityContext") or {},
                        **(container.get("securityContext") or {}))
        expected = {"runAsNonRoot": True, "readOnlyRootFilesystem": True,
                    "allowPrivilegeEscalation": False}
        for key, value in expected.items():
            if security.get(key) is not value:
                self.error(where, f"securityContext.{key} must be {str(value).lower()}")
        if (security.get("capabilities") or {}).get("drop") != ["ALL"]:
            self.error(where, "securityContext.capabilities.drop must be [ALL]")
        if (security.get("seccompProfile") or {}).get("type") != "RuntimeDefault":
            self.error(where, "securityContext.seccompProfile.type must be RuntimeDefault")
        if str(security.get("runAsUser")) != str(uid):
            self.error(where, f"runAsUser {security.get('runAsUser')} is not the image's "
                              f"USER {uid}")

    def resources_set(self, where, container):
        resources = container.get("resources") or {}
        for part in ("requests", "limits"):
            for r in ("cpu", "memory"):
                if r not in (resources.get(part) or {}):
                    self.error(where, f"resources.{part}.{r} is not set")

    def server_container(self, where, pod, c, image):
        """Probes, resources, securityContext and environment of a safetymapd container; returns
        its named ports."""
        named_ports = {p.get("name"): p.get("containerPort") for p in c.get("ports", [])}
        for p in named_ports.values():
            self.port(where + " containerPort", p)
        for probe in ("livenessProbe", "readinessProbe", "startupProbe"):
            grpc_probe = (c.get(probe) or {}).get("grpc")
            if grpc_probe is None:
                self.error(where, f"{probe} must be a native gRPC probe")
                continue
            self.port(where + " " + probe, grpc_probe.get("port"))
            service = grpc_probe.get("service")
            if service is not None and service != HEALTH_SERVICE:
                self.error(where, f"{probe} service '{service}': safetymapd reports "
                                  f"'' and '{HEALTH_SERVICE}'")
        if not self.daemon_reports_health_of_service():
            self.error(where, f"server/daemon.cpp does not report health for {HEALTH_SERVICE}")
        self.resources_set(where, c)
        self.container_security(where, pod, c, str(image.get("user") or "").split(":")[0])
        env = {e["name"]: e.get("value") for e in c.get("env", [])}
        if env.get("SAFETYMAP_ROBOTS_DIR", image["env"].get("SAFETYMAP_ROBOTS_DIR")) != \
                image["env"].get("SAFETYMAP_ROBOTS_DIR"):
            self.error(where, "SAFETYMAP_ROBOTS_DIR differs from the image's")
        return named_ports

    def check_kubernetes(self, image):
        folder = os.path.join("deploy", "kubernetes")
        objects = {kind: value for (kind, _), value in self.load_manifests(folder).items()}
        for kind in ("Deployment", "Service", "PersistentVolumeClaim", "ConfigMap"):
            if kind not in objects:
                self.error(folder, f"no {kind}")
                return
        kustomize = objects.get("Kustomization")
        if kustomize:
            self.kustomization_resources(folder, *kustomize)

        where, deployment = objects["Deployment"]
        pod = deployment["spec"]["template"]["spec"]
        labels = deployment["spec"]["template"]["metadata"].get("labels", {})
        if deployment["spec"].get("replicas") != 1:
            self.error(where, "replicas must be 1 (one SQLite writer)")
        containers = pod.get("containers", [])
        if len(containers) != 1:
            self.error(where, "want one container")
            return
        c = containers[0]
        values = self.command(where + " args", ["safetymapd"] + c.get("args", []))
        named_ports = self.server_container(where, pod, c, image)

        volumes = {v["name"]: v for v in pod.get("volumes", [])}
        mounts = {m["mountPath"]: m["name"] for m in c.get("volumeMounts", [])}
        pvc_where, pvc = objects["PersistentVolumeClaim"]
        data = volumes.get(mounts.get("/data"), {})
        if (data.get("persistentVolumeClaim") or {}).get("claimName") != pvc["metadata"]["name"]:
            self.error(where, f"/data is not the PersistentVolumeClaim {pvc['metadata']['name']}")
        cm_where, cm = objects["ConfigMap"]
        config_path = values.get("config", "")
        config_volume = volumes.get(mounts.get(os.path.dirname(config_path)), {})
        if (config_volume.get("configMap") or {}).get("name") != cm["metadata"]["name"]:
            self.error(where, f"--config {config_path} is not in the ConfigMap "
                              f"{cm['metadata']['name']}")
        key = os.path.basename(config_path)
        if key not in cm.get("data", {}):
            self.error(cm_where, f"data has no key '{key}' (the file --config names)")
        else:
            config = self.config(f"{cm_where} {key}", cm["data"][key])
            self.db_on_volume(f"{cm_where} {key}", config, "/data")

        svc_where, svc = objects["Service"]
        if svc["spec"].get("selector") != {k: labels.get(k) for k in svc["spec"].get("selector", {})}:
            self.error(svc_where, "selector does not match the Deployment's pod labels")
        for p in svc["spec"].get("ports", []):
            self.port(svc_where + " port", p.get("port"))
            target = p.get("targetPort")
            self.port(svc_where + " targetPort", named_ports.get(target, target))

    # ---- Kubernetes: replicas with PostgreSQL ---------------------------------------------------

    def load_manifests(self, folder):
        """{(kind, name): (file, object)} of every YAML document in the folder."""
        objects = {}
        for file in sorted(os.listdir(self.path(folder))):
            if not file.endswith(".yaml"):
                continue
            where = f"{folder}/{file}"
            try:
                docs = [d for d in yaml.safe_load_all(self.read(folder, file)) if d]
            except yaml.YAMLError as e:
                self.error(where, f"YAML does not parse: {e}")
                continue
            for d in docs:
                if not isinstance(d, dict) or "kind" not in d or "apiVersion" not in d:
                    self.error(where, "a document without kind and apiVersion")
                    continue
                objects[(d["kind"], (d.get("metadata") or {}).get("name"))] = (where, d)
        return objects

    def kustomization_resources(self, folder, where, kustomization):
        """The kustomization lists every other YAML file of its folder."""
        listed = set(kustomization.get("resources", []))
        present = {f for f in os.listdir(self.path(folder))
                   if f.endswith(".yaml") and f != "kustomization.yaml"}
        if listed != present:
            self.error(where, f"resources {sorted(listed)} != files {sorted(present)}")

    @staticmethod
    def selects(selector, labels):
        return bool(selector) and all(labels.get(k) == v for k, v in selector.items())

    def generated_secrets(self, folder, kustomization):
        """{secret name: {key: literal value, or None for a file}} of the secretGenerator, whose
        files must be ignored by git (they hold the password)."""
        where = f"{folder}/kustomization.yaml"
        ignored = []
        if os.path.isfile(self.path(folder, ".gitignore")):
            ignored = [line.strip() for line in self.read(folder, ".gitignore").splitlines()
                       if line.strip() and not line.startswith("#")]
        secrets = {}
        for generator in kustomization.get("secretGenerator") or []:
            keys = {}
            for literal in generator.get("literals") or []:
                key, _, value = str(literal).partition("=")
                keys[key] = value
                self.no_password_literal(f"{where} secretGenerator {generator.get('name')}",
                                         [value])
            for file in generator.get("files") or []:
                key, eq, path = str(file).partition("=")
                path = path if eq else key
                keys[os.path.basename(key)] = None
                if not any(fnmatch.fnmatch(path, pattern) for pattern in ignored):
                    self.error(where, f"secretGenerator file '{path}' holds a secret: "
                                      f"{folder}/.gitignore must ignore it")
            secrets[generator.get("name")] = keys
        return secrets

    def check_kubernetes_replicas(self, image):
        folder = os.path.join("deploy", "kubernetes", "replicas")
        objects = self.load_manifests(folder)
        by_kind = {}
        for (kind, _), value in objects.items():
            by_kind.setdefault(kind, []).append(value)
        for kind in ("Kustomization", "Deployment", "Service", "PodDisruptionBudget", "ConfigMap",
                     "StatefulSet"):
            if kind not in by_kind:
                self.error(folder, f"no {kind}")
                return
        k_where, kustomization = by_kind["Kustomization"][0]
        self.kustomization_resources(folder, k_where, kustomization)
        secrets = self.generated_secrets(folder, kustomization)
        if "Secret" in by_kind:
            self.error(by_kind["Secret"][0][0], "a Secret manifest: the password belongs in the "
                                                "secretGenerator's file, which git ignores")

        def secret_key(where, ref):
            """The value of a secretKeyRef / Secret volume key (None: a file), checking it."""
            name, key = ref.get("name"), ref.get("key")
            if name not in secrets:
                self.error(where, f"Secret '{name}' is not one the kustomization generates")
                return None
            if key not in secrets[name]:
                self.error(where, f"Secret '{name}' has no key '{key}'")
                return None
            return secrets[name][key]

        def secret_volume_keys(where, volume):
            secret = volume.get("secret") or {}
            keys = [i.get("key") for i in secret.get("items") or []] or \
                list(secrets.get(secret.get("secretName"), {}))
            return {k: secret_key(where, {"name": secret.get("secretName"), "key": k})
                    for k in keys}

        # PostgreSQL: a StatefulSet with its claim template, password from a Secret file
        p_where, statefulset = by_kind["StatefulSet"][0]
        p_pod = statefulset["spec"]["template"]["spec"]
        p_labels = statefulset["spec"]["template"]["metadata"].get("labels", {})
        p_containers = p_pod.get("containers", [])
        if len(p_containers) != 1:
            self.error(p_where, "want one PostgreSQL container")
            return
        pg = p_containers[0]
        if not re.fullmatch(r"postgres:15(-[a-z]+)?", str(pg.get("image"))):
            self.error(p_where, f"image '{pg.get('image')}': want postgres:15")
        p_env = {e["name"]: e for e in pg.get("env", [])}
        self.no_password_variables(p_where, p_env)
        claims = [t["metadata"]["name"]
                  for t in statefulset["spec"].get("volumeClaimTemplates") or []]
        p_mounts = {m["mountPath"]: m["name"] for m in pg.get("volumeMounts", [])}
        if not claims or p_mounts.get("/var/lib/postgresql/data") not in claims:
            self.error(p_where, "no volumeClaimTemplates claim mounted at /var/lib/postgresql/data")
        p_volumes = {v["name"]: v for v in p_pod.get("volumes", [])}
        password_file = (p_env.get("POSTGRES_PASSWORD_FILE") or {}).get("value", "")
        volume = p_volumes.get(p_mounts.get(os.path.dirname(password_file)), {})
        keys = secret_volume_keys(p_where, volume) if volume.get("secret") else {}
        if os.path.basename(password_file) not in keys:
            self.error(p_where, f"POSTGRES_PASSWORD_FILE '{password_file}' is not a file of a "
                                "Secret volume")
        self.resources_set(p_where, pg)
        self.container_security(p_where, p_pod, pg, 999)
        user = (p_env.get("POSTGRES_USER") or {}).get("value", "postgres")
        dbname = (p_env.get("POSTGRES_DB") or {}).get("value", user)
        pg_ports = {p.get("name"): p.get("containerPort") for p in pg.get("ports", [])}
        pg_service = objects.get(("Service", statefulset["spec"].get("serviceName")))
        if pg_service is None:
            self.error(p_where, f"serviceName '{statefulset['spec'].get('serviceName')}' is no "
                                "Service of the folder")
            return
        pg_service_port = None
        for p in pg_service[1]["spec"].get("ports", []):
            pg_service_port = p.get("port")
            if pg_ports.get(p.get("targetPort"), p.get("targetPort")) != 5432:
                self.error(pg_service[0], "targetPort is not PostgreSQL's port 5432")
        if not self.selects(pg_service[1]["spec"].get("selector"), p_labels):
            self.error(pg_service[0], "selector does not match the StatefulSet's pod labels")

        # the replicas
        where, deployment = by_kind["Deployment"][0]
        pod = deployment["spec"]["template"]["spec"]
        labels = deployment["spec"]["template"]["metadata"].get("labels", {})
        if deployment["spec"].get("replicas") != 3:
            self.error(where, f"replicas {deployment['spec'].get('replicas')}: want 3 replicas")
        if (deployment["spec"].get("strategy") or {}).get("type") == "Recreate":
            self.error(where, "strategy Recreate stops every replica at once")
        if self.selects(deployment["spec"]["selector"].get("matchLabels"), p_labels):
            self.error(where, "the Deployment's selector also selects the database pods")
        containers = pod.get("containers", [])
        if len(containers) != 1:
            self.error(where, "want one container")
            return
        c = containers[0]
        env = {e["name"]: e for e in c.get("env", [])}
        self.no_password_variables(where, env)
        args = []
        for arg in c.get("args", []):
            def expand(m):
                variable = env.get(m.group(1))
                if variable is None:
                    self.error(where, f"args: $({m.group(1)}) is not in the container's env")
                    return m.group(0)
                if "value" in variable:
                    return str(variable["value"])
                ref = (variable.get("valueFrom") or {}).get("secretKeyRef")
                value = secret_key(where + f" env {m.group(1)}", ref) if ref else None
                return value if value is not None else m.group(0)
            args.append(re.sub(r"\$\(([A-Za-z_][A-Za-z0-9_]*)\)", expand, str(arg)))
        self.no_password_literal(where + " args", c.get("args", []))
        self.no_password_literal(where + " args", args)
        values = self.command(where + " args", ["safetymapd"] + args)
        named_ports = self.server_container(where, pod, c, image)
        fields = self.dsn_fields(where + " --db", values.get("db", ""))
        expected = {"host": pg_service[1]["metadata"]["name"], "port": pg_service_port,
                    "user": user, "dbname": dbname}
        for key, want in expected.items():
            if fields and fields.get(key, 5432 if key == "port" else None) != want:
                self.error(where, f"--db {key} '{fields.get(key)}' is not the database's '{want}'")

        volumes = {v["name"]: v for v in pod.get("volumes", [])}
        mounts = {m["mountPath"]: m["name"] for m in c.get("volumeMounts", [])}
        config_path = values.get("config", "")
        config_volume = volumes.get(mounts.get(os.path.dirname(config_path)), {})
        cm = objects.get(("ConfigMap", (config_volume.get("configMap") or {}).get("name")))
        if cm is None:
            self.error(where, f"--config {config_path} is not in a ConfigMap of the folder")
        elif os.path.basename(config_path) not in cm[1].get("data", {}):
            self.error(cm[0], f"data has no key '{os.path.basename(config_path)}'")
        else:
            config = self.config(f"{cm[0]} {os.path.basename(config_path)}",
                                 cm[1]["data"][os.path.basename(config_path)])
            if str(config.get("listen", "")).rpartition(":")[0] != "0.0.0.0":
                self.error(cm[0], "listen host: a container must listen on 0.0.0.0")

        # The password file: a Secret volume is group-readable under fsGroup (0440) and root's
        # without it, and safetymapd refuses both; an initContainer copies it with mode 0600.
        password_path = values.get("db-password-file")
        if password_path is None:
            self.error(where, "safetymapd needs --db-password-file (the password is no DSN's)")
        else:
            volume = volumes.get(mounts.get(os.path.dirname(password_path)), {})
            copies = []
            for init in pod.get("initContainers") or []:
                i_where = f"{where} initContainer {init.get('name')}"
                command = init.get("command", []) + init.get("args", [])
                self.no_password_literal(i_where, command)
                self.resources_set(i_where, init)
                self.container_security(i_where, pod, init,
                                        str(image.get("user") or "").split(":")[0])
                if command[:3] not in (["install", "-m", "0600"], ["install", "-m", "0400"]) or \
                        len(command) != 5:
                    continue
                source, dest = command[3], command[4]
                i_mounts = {m["mountPath"]: m["name"] for m in init.get("volumeMounts", [])}
                src_volume = volumes.get(i_mounts.get(os.path.dirname(source)), {})
                if not src_volume.get("secret") or \
                        os.path.basename(source) not in secret_volume_keys(i_where, src_volume):
                    self.error(i_where, f"copies '{source}', which is no file of a Secret volume")
                if i_mounts.get(os.path.dirname(dest)) == mounts.get(os.path.dirname(dest)):
                    copies.append(dest)
            if volume.get("secret"):
                self.error(where, f"--db-password-file {password_path} is on a Secret volume, "
                                  "which safetymapd refuses (group-readable under fsGroup); "
                                  "copy it with an initContainer (install -m 0600)")
            elif "emptyDir" not in volume or password_path not in copies:
                self.error(where, f"--db-password-file {password_path}: no initContainer copies "
                                  "the Secret's password there (install -m 0600 SECRET FILE)")

        services = [v for (kind, name), v in objects.items()
                    if kind == "Service" and name != pg_service[1]["metadata"]["name"]]
        if len(services) != 1:
            self.error(folder, "want one Service for the replicas besides the database's")
            return
        svc_where, svc = services[0]
        if svc["spec"].get("clusterIP") != "None":
            self.error(svc_where, "the replicas' Service must be headless (clusterIP: None): "
                                  "dns:/// then resolves to every replica")
        if not self.selects(svc["spec"].get("selector"), labels):
            self.error(svc_where, "selector does not match the Deployment's pod labels")
        if self.selects(svc["spec"].get("selector"), p_labels):
            self.error(svc_where, "selector also selects the database pods")
        for p in svc["spec"].get("ports", []):
            self.port(svc_where + " port", p.get("port"))
            target = p.get("targetPort")
            self.port(svc_where + " targetPort", named_ports.get(target, target))

        pdb_where, pdb = by_kind["PodDisruptionBudget"][0]
        selector = (pdb["spec"].get("selector") or {}).get("matchLabels")
        if not self.selects(selector, labels):
            self.error(pdb_where, "selector selects no pod of the Deployment (its labels "
                                  f"{labels})")
        if self.selects(selector, p_labels):
            self.error(pdb_where, "selector also selects the database pods")
        min_available = pdb["spec"].get("minAvailable")
        if not isinstance(min_available, int) or not 1 <= min_available < 3:
            self.error(pdb_where, f"minAvailable {min_available}: want 1 or 2 of the 3 replicas "
                                  "(3 blocks every eviction)")

    # ---- systemd --------------------------------------------------------------------------------

    def check_systemd(self):
        where = "deploy/systemd/safetymapd.service"
        section, entries = None, {}
        for number, line in enumerate(self.read("deploy", "systemd", "safetymapd.service")
                                      .splitlines(), 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            if re.fullmatch(r"\[[A-Za-z]+\]", line):
                section = line[1:-1]
                if section not in SYSTEMD_KEYS:
                    self.error(where, f"line {number}: unknown section [{section}]")
                continue
            key, eq, value = line.partition("=")
            if not eq or section is None:
                self.error(where, f"line {number}: '{line}' is not KEY=VALUE in a section")
                continue
            if key not in SYSTEMD_KEYS.get(section, set()):
                self.error(where, f"line {number}: unknown key {key} in [{section}]")
            entries.setdefault(key, []).append(value)
        for key, value in SYSTEMD_HARDENING.items():
            if value not in entries.get(key, []):
                self.error(where, f"hardening: want {key}={value}")
        exec_start = shlex.split((entries.get("ExecStart") or [""])[0])
        if not exec_start or exec_start[0] != "/usr/local/bin/safetymapd":
            self.error(where, "ExecStart must run /usr/local/bin/safetymapd")
        values = self.command(where + " ExecStart", exec_start)
        config_path = values.get("config", "")
        installed = self.read("deploy", "systemd", "safetymapd.service")
        if f"deploy/systemd/safetymapd.json {config_path}" not in installed:
            self.error(where, f"--config {config_path}: the install steps do not put "
                              "deploy/systemd/safetymapd.json there")
        config = self.config("deploy/systemd/safetymapd.json",
                             self.read("deploy", "systemd", "safetymapd.json"))
        state = (entries.get("StateDirectory") or [""])[0]
        if os.path.dirname(config.get("db", "")) != f"/var/lib/{state}":
            self.error("deploy/systemd/safetymapd.json",
                       f"db '{config.get('db')}' is not in StateDirectory /var/lib/{state}")
        for env in entries.get("Environment", []):
            name, _, value = env.partition("=")
            if name == "SAFETYMAP_ROBOTS_DIR" and f"{os.path.dirname(value)}/" not in installed:
                self.error(where, f"SAFETYMAP_ROBOTS_DIR={value}: not where the install steps "
                                  "copy robots/")

    # ---- everything -----------------------------------------------------------------------------

    def readme_install(self):
        readme = self.read("README.md")
        blocks = re.findall(r"```sh\n(.*?)```", readme, re.S)
        commands = [b.strip() for b in blocks[:2]]
        firsts = {c.split("&&")[0].strip() for c in commands}
        if len(firsts) != 1:
            self.error("README.md", "the two first commands do not start with the same install step")
        return sorted(firsts)[0] if firsts else ""

    def run(self):
        image = self.check_dockerfile(self.readme_install())
        self.check_compose(image)
        self.check_compose_replicas(image)
        self.check_kubernetes(image)
        self.check_kubernetes_replicas(image)
        self.check_systemd()
        values = {p for _, p in self.ports}
        if values != {PORT}:
            for where, p in self.ports:
                if p != PORT:
                    self.error(where, f"port {p} differs from {PORT} used elsewhere")
        return self.errors


# ---- mutants: each break of a copy must be reported with this text -----------------------------

MUTANTS = [
    ("deploy/kubernetes/service.yaml", "port: 50051", "port: 50052", "port 50052 differs"),
    ("server/daemon.cpp", "SafetyMap::service_full_name()", "SafetyMap::Stub::name()",
     "does not report health for safetymap.v1.SafetyMap"),
    ("proto/safetymap/v1/safetymap.proto", "package safetymap.v1;", "package safetymap.v2;",
     "does not report health for safetymap.v1.SafetyMap"),
    ("deploy/kubernetes/deployment.yaml", '"--config"', '"--confg"', "unknown flag --confg"),
    ("deploy/kubernetes/configmap.yaml", '"threads"', '"worker-threads"',
     "unknown setting 'worker-threads'"),
    ("deploy/kubernetes/configmap.yaml", '"threads": 8', '"threads": -1', "rejects the config"),
    ("deploy/kubernetes/deployment.yaml", "readOnlyRootFilesystem: true",
     "readOnlyRootFilesystem: false", "readOnlyRootFilesystem must be true"),
    ("deploy/kubernetes/deployment.yaml", "drop: [ALL]", "drop: [NET_RAW]",
     "capabilities.drop must be [ALL]"),
    ("deploy/kubernetes/deployment.yaml", "claimName: safetymap-data", "claimName: other",
     "/data is not the PersistentVolumeClaim"),
    ("deploy/kubernetes/deployment.yaml", "  replicas: 1", "  replicas: 1\n   bad: [", "does not parse"),
    ("deploy/Dockerfile", "COPY robots/ ", "COPY robotz/ ", "COPY source 'robotz/' does not exist"),
    ("deploy/Dockerfile", "RUN bash scripts/install-deps.sh",
     "RUN apt-get update && apt-get install -y cmake", "never RUNs the README's install script"),
    ("deploy/Dockerfile", "libsqlite3-0 ", "", "does not install libsqlite3-0"),
    ("deploy/Dockerfile", "libfmt9", "libfmt9 libnlopt-cxx0",
     "installs libnlopt-cxx0, which holds no library"),
    ("deploy/Dockerfile", '"health"', '"healthz"', "'safetymap health'"),
    ("deploy/Dockerfile", "USER 10001:10001", "USER root", "non-root uid"),
    ("deploy/Dockerfile", "EXPOSE 50051", "EXPOSE 8080", "port 8080 differs"),
    ("deploy/Dockerfile", "-DSAFETYMAP_BUILD_BENCH=OFF", "-DSAFETYMAP_BUILD_BENCHES=OFF",
     "-DSAFETYMAP_BUILD_BENCHES is not an option"),
    ("deploy/Dockerfile", "build/cli/safetymap /usr", "build/cli/safetymapx /usr",
     "the build has no cli/safetymapx"),
    ("deploy/Dockerfile.dockerignore", "**/__pycache__/", "robots", "excluded by the .dockerignore"),
    ("deploy/safetymapd.json", '"/data/safetymap.db"', '"/var/safetymap.db"',
     "is not on the volume /data"),
    ("deploy/compose.yaml", "--no-progress", "--no-progres", "unknown flag --no-progres"),
    ("deploy/compose.yaml", "robots/ur5e.urdf", "robots/ur10.urdf", "is not a robot the image ships"),
    ("deploy/compose.yaml", "condition: service_healthy", "condition: service_started",
     "must depend on safetymapd being healthy"),
    ("deploy/compose.yaml", "services:", "services:\n\tbad", "does not parse"),
    ("deploy/compose.replicas.yaml", "      replicas: 3", "      replicas: 1", "want 3 replicas"),
    ("deploy/compose.replicas.yaml", '"--db-password-file", "/run/secrets/db_password"',
     '"--db-passwd-file", "/run/secrets/db_password"', "unknown flag --db-passwd-file"),
    ("deploy/compose.replicas.yaml", '"--db-password-file", "/run/secrets/db_password"',
     '"--db-password-file", "/run/secrets/other"', "is not the secret PostgreSQL's password"),
    ("deploy/compose.replicas.yaml", '"postgresql://safetymap@postgres:5432',
     '"postgresql://safetymap:hunter2@postgres:5432', "a password in a command line"),
    ("deploy/compose.replicas.yaml", "POSTGRES_PASSWORD_FILE: /run/secrets/db_password",
     "POSTGRES_PASSWORD: hunter2", "environment POSTGRES_PASSWORD: a password literal"),
    ("deploy/compose.replicas.yaml", "postgres:5432/safetymap?", "postgres:5432/other?",
     "--db dbname 'other' is not"),
    ("deploy/compose.replicas.yaml", "safetymap register --server dns:///safetymapd:50051",
     "safetymap register --server safetymapd:50051", "must reach every replica"),
    ("deploy/compose.replicas.yaml", "file: ${SAFETYMAP_DB_PASSWORD_FILE:?",
     "file: ./db-password #", "want file: ${VARIABLE:?message}"),
    ("deploy/compose.replicas.yaml", '"--host", "127.0.0.1", "--username"',
     '"--host", "/var/run/postgresql", "--username"', "must ask over TCP"),
    ("deploy/compose.replicas.yaml", "postgres:\n        condition: service_healthy",
     "postgres:\n        condition: service_started", "must depend on postgres being healthy"),
    ("deploy/compose.replicas.yaml", '"127.0.0.1::50051"', '"127.0.0.1:50051:50051"',
     "cannot share one host port"),
    ("deploy/compose.replicas.yaml", "services:", "services:\n\tbad", "does not parse"),
    ("deploy/kubernetes/replicas/deployment.yaml", "  replicas: 3", "  replicas: 2",
     "want 3 replicas"),
    ("deploy/kubernetes/replicas/deployment.yaml", '"$(SAFETYMAP_DB)"',
     '"postgresql://safetymap:hunter2@safetymap-postgres/safetymap"',
     "a password in a command line"),
    ("deploy/kubernetes/replicas/deployment.yaml", '"$(SAFETYMAP_DB)"', '"$(SAFETYMAP_DSN)"',
     "$(SAFETYMAP_DSN) is not in the container's env"),
    ("deploy/kubernetes/replicas/deployment.yaml", "key: dsn", "key: url", "has no key 'url'"),
    ("deploy/kubernetes/replicas/deployment.yaml", '"install", "-m", "0600"',
     '"install", "-m", "0644"', "no initContainer copies the Secret's password"),
    ("deploy/kubernetes/replicas/deployment.yaml", "service: safetymap.v1.SafetyMap",
     "service: safetymap.v2.SafetyMap", "readinessProbe service 'safetymap.v2.SafetyMap'"),
    ("deploy/kubernetes/replicas/deployment.yaml", '"--db-password-file"',
     '"--db-password-fil"', "unknown flag --db-password-fil"),
    ("deploy/kubernetes/replicas/service.yaml", "clusterIP: None", "clusterIP: 10.96.0.10",
     "must be headless"),
    ("deploy/kubernetes/replicas/service.yaml",
     "    app.kubernetes.io/component: server\n  ports:", "  ports:",
     "selector also selects the database pods"),
    ("deploy/kubernetes/replicas/pdb.yaml", "      app.kubernetes.io/component: server",
     "      app.kubernetes.io/component: database", "selects no pod of the Deployment"),
    ("deploy/kubernetes/replicas/pdb.yaml", "minAvailable: 2", "minAvailable: 3",
     "blocks every eviction"),
    ("deploy/kubernetes/replicas/postgres.yaml", "volumeClaimTemplates:", "volumeClaimTemplatez:",
     "no volumeClaimTemplates claim"),
    ("deploy/kubernetes/replicas/postgres.yaml", "value: /etc/postgres-secret/password",
     "value: /etc/other/password", "is not a file of a Secret volume"),
    ("deploy/kubernetes/replicas/postgres.yaml", "runAsUser: 999", "runAsUser: 0",
     "runAsUser 0 is not"),
    ("deploy/kubernetes/replicas/kustomization.yaml", "  - pdb.yaml\n", "", "!= files"),
    ("deploy/kubernetes/replicas/kustomization.yaml", "@safetymap-postgres:5432",
     "@elsewhere:5432", "--db host 'elsewhere' is not the database's"),
    ("deploy/kubernetes/replicas/.gitignore", "\ndb-password", "\ndb-passwd", "must ignore it"),
    ("deploy/kubernetes/replicas/pdb.yaml", "apiVersion: policy/v1",
     "apiVersion: v1\nkind: Secret\nmetadata:\n  name: safetymap-db\nstringData:\n"
     "  password: hunter2\n---\napiVersion: policy/v1", "a Secret manifest"),
    ("deploy/kubernetes/replicas/deployment.yaml", "name: safetymap-db\n                  key: dsn",
     "name: safetymap-database\n                  key: dsn",
     "Secret 'safetymap-database' is not one the kustomization generates"),
    ("deploy/systemd/safetymapd.service", "ProtectSystem=strict", "ProtectSytem=strict",
     "unknown key ProtectSytem"),
    ("deploy/systemd/safetymapd.service", "NoNewPrivileges=yes", "NoNewPrivileges=no",
     "want NoNewPrivileges=yes"),
    ("deploy/systemd/safetymapd.json", '"/var/lib/safetymap/', '"/var/lib/other/',
     "is not in StateDirectory"),
    ("deploy/systemd/safetymapd.json", '"log-level": "info"', '"log-levl": "info"',
     "unknown setting 'log-levl'"),
]


def copy_tree(source, dest):
    for part in ("README.md", "deploy", "robots", "scripts", "web", "engine/robot_source.cpp",
                 "server/daemon.cpp", "proto/safetymap/v1/safetymap.proto"):
        src, dst = os.path.join(source, part), os.path.join(dest, part)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        (shutil.copytree if os.path.isdir(src) else shutil.copy)(src, dst)


def mutants(source, build):
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        pristine = os.path.join(tmp, "pristine")
        copy_tree(source, pristine)
        # The unbroken copy must pass, so that each break is what gets reported.
        pristine_errors = Checker(pristine, build).run()
        if pristine_errors:
            print(f"PRISTINE COPY reports {pristine_errors}")
            failures += 1
        for file, old, new, expected in MUTANTS:
            tree = os.path.join(tmp, "mutant")
            shutil.rmtree(tree, ignore_errors=True)
            shutil.copytree(pristine, tree)
            path = os.path.join(tree, file)
            with open(path, encoding="utf-8") as f:
                text = f.read()
            if text.count(old) != 1:
                print(f"MUTANT SETUP {file}: '{old}' occurs {text.count(old)} times, want once")
                failures += 1
                continue
            with open(path, "w", encoding="utf-8") as f:
                f.write(text.replace(old, new))
            errors = Checker(tree, build).run()
            if any(expected in e for e in errors):
                print(f"caught   {file}: '{old}' -> '{new}'")
            else:
                print(f"MISSED   {file}: '{old}' -> '{new}': want an error containing "
                      f"'{expected}', got {errors}")
                failures += 1
    return failures


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", required=True)
    parser.add_argument("--build", required=True)
    parser.add_argument("--mutants", action="store_true")
    args = parser.parse_args()
    if args.mutants:
        failures = mutants(args.source, args.build)
        print(f"{len(MUTANTS) - failures} of {len(MUTANTS)} broken copies reported")
        return 1 if failures else 0
    errors = Checker(args.source, args.build).run()
    for e in errors:
        print(e)
    print(f"deploy_check: {len(errors)} problem(s)")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
