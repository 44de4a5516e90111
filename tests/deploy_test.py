#!/usr/bin/env python3
"""The deployment as CI can check it without a Docker engine.

  deploy_test.py SOURCE_DIR BIN_DIR

- promtool: the cell's and the fleet's Prometheus configs, the alert rules
  and their unit tests (deploy/prometheus/);
- docker-compose config for the cell and for the twin profile;
- the compose file against the tree: every visforce service runs a binary
  that is built, with a config that exists for both `cell` and `twin`,
  whose gRPC and metrics ports are the service's defaults (the loopback
  configs in deploy/config/local), a healthcheck on that gRPC port, and a
  Prometheus target on that metrics port;
- the certificate paths: every cell and twin config serves TLS with client
  certificates and authorization, its own certificate and the CA from
  /etc/visforce/certs (the compose file's certs volume), identities that
  scripts/dev-ca makes;
- every cell and twin config starts its binary (device addresses and
  stores moved to loopback / a temporary directory, ports to 0, the
  certificates made by scripts/dev-ca) and answers the compose
  healthcheck (`visforce --cacert=... health`) over TLS;
- the Dockerfile's runtime packages are exactly those of the shared
  libraries the binaries load (ldd, dpkg -S).
"""
import os
import re
import signal
import subprocess
import sys
import tempfile
import unittest

import yaml

SRC, BIN = sys.argv[1], sys.argv[2]
DEPLOY = os.path.join(SRC, "deploy")
SERVICES = ["coordinator", "tracking", "sensor", "calibration", "metrology",
            "planning", "motion"]
# In debian:12-slim already (dpkg and apt need them).
BASE_IMAGE_PACKAGES = {"libc6", "libgcc-s1", "libstdc++6", "liblzma5", "zlib1g"}


def run(args, **kw):
    return subprocess.run(args, capture_output=True, text=True, **kw)


def ports(config_text):
    m = re.search(r'server \{\s*listen: "[^"]*:(\d+)" metrics_listen: "[^"]*:(\d+)"',
                  config_text)
    return (int(m.group(1)), int(m.group(2))) if m else None


def read(path):
    with open(path) as f:
        return f.read()


class Prometheus(unittest.TestCase):
    def promtool(self, *args):
        r = run(["promtool", *args], cwd=os.path.join(DEPLOY, "prometheus"))
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)

    def test_configs(self):
        self.promtool("check", "config", "prometheus.yml")
        self.promtool("check", "config", "federation.yml")

    def test_rules_and_their_unit_tests(self):
        self.promtool("check", "rules", "alerts.yml")
        self.promtool("test", "rules", "alerts_test.yml")


class Compose(unittest.TestCase):
    compose_file = os.path.join(DEPLOY, "docker-compose.yml")

    def config(self, env, *extra):
        r = run(["docker-compose", "-f", self.compose_file, *extra, "config"],
                env={**os.environ, **env})
        self.assertEqual(r.returncode, 0, r.stderr)
        return yaml.safe_load(r.stdout)

    def test_cell_and_twin_are_valid(self):
        cell = self.config({})
        # docker-compose 1.29 lists profiled services too; only `twin` runs it.
        self.assertEqual(cell["services"]["cellsim"]["profiles"], ["twin"])
        twin = self.config({"VISFORCE_CONFIG": "twin"}, "--profile", "twin")
        self.assertIn("cellsim", twin["services"])
        for name in SERVICES:
            self.assertIn(f"/etc/visforce/twin/{name}.textproto",
                          " ".join(twin["services"][name]["command"]))
            self.assertIn(f"/etc/visforce/cell/{name}.textproto",
                          " ".join(cell["services"][name]["command"]))

    def test_services_match_the_tree(self):
        compose = self.config({"VISFORCE_CONFIG": "twin"}, "--profile", "twin")
        prometheus = read(os.path.join(DEPLOY, "prometheus", "prometheus.yml"))
        for name in SERVICES + ["cellsim"]:
            with self.subTest(service=name):
                s = compose["services"][name]
                self.assertEqual(s["network_mode"], "host")
                self.assertEqual(s["command"][0], f"visforce-{name}")
                self.assertTrue(os.access(os.path.join(BIN, f"visforce-{name}"),
                                          os.X_OK))
                default = ports(read(os.path.join(DEPLOY, "config", "local",
                                                  f"{name}.textproto")))
                kinds = ["twin"] if name == "cellsim" else ["cell", "twin"]
                for kind in kinds:
                    text = read(os.path.join(DEPLOY, "config", kind,
                                             f"{name}.textproto"))
                    self.assertEqual(ports(text), default, f"{kind}/{name}")
                    self.assertIn(f'listen: "0.0.0.0:{default[0]}"', text)
                self.assertEqual(s["healthcheck"]["test"],
                                 ["CMD", "visforce", f"--cacert={CERTS}/ca.crt",
                                  "health", f"127.0.0.1:{default[0]}"])
                self.assertIn(f'job_name: visforce-{name}\n    static_configs: '
                              f'[{{targets: ["127.0.0.1:{default[1]}"]}}]',
                              prometheus)
        self.assertIn("SYS_NICE", compose["services"]["motion"]["cap_add"])


CERTS = "/etc/visforce/certs"


def dev_ca_identities():
    """The identities scripts/dev-ca makes (its SERVICES and CLIENTS)."""
    text = read(os.path.join(SRC, "scripts", "dev-ca"))
    names = []
    for var in ["SERVICES", "CLIENTS"]:
        m = re.search(var + r"=\(([^)]*)\)", text)
        names += m.group(1).split()
    return names


class Certificates(unittest.TestCase):
    def test_cert_paths_are_consistent(self):
        compose = yaml.safe_load(read(os.path.join(DEPLOY,
                                                   "docker-compose.yml")))
        identities = dev_ca_identities()
        for name in SERVICES + ["cellsim"]:
            with self.subTest(service=name):
                self.assertIn(name, identities)
                volumes = compose["services"][name]["volumes"]
                self.assertIn("${VISFORCE_CERTS:-./certs}:" + CERTS + ":ro",
                              volumes)
                kinds = ["twin"] if name == "cellsim" else ["cell", "twin"]
                for kind in kinds:
                    text = read(os.path.join(DEPLOY, "config", kind,
                                             f"{name}.textproto"))
                    own = {"cert_file": f"{CERTS}/{name}.crt",
                           "key_file": f"{CERTS}/{name}.key"}
                    tls = re.search(r"\btls \{([^}]*)\}", text).group(1)
                    client = re.search(r"client_tls \{([^}]*)\}", text).group(1)
                    for block, extra in [(tls, {"client_ca_file": f"{CERTS}/ca.crt"}),
                                         (client, {"ca_file": f"{CERTS}/ca.crt"})]:
                        for field, path in {**own, **extra}.items():
                            self.assertIn(f'{field}: "{path}"', block,
                                          f"{kind}/{name}")
                    self.assertIn("require_client_cert: true", tls)
                    self.assertRegex(text, r"authorization \{\s*enabled: true")
                    # Every path under the certs volume is one dev-ca makes.
                    for path in re.findall(CERTS + r'/([^"]*)"', text):
                        stem = path.rsplit(".", 1)[0]
                        self.assertTrue(path == "ca.crt" or stem in identities,
                                        f"{kind}/{name}: {path}")
                    for who in re.findall(r'identity: "([^"]*)"', text):
                        self.assertTrue(who == "*" or who in identities,
                                        f"{kind}/{name}: rule for {who}")


# Each shipped cell / twin config starts its binary: the device addresses
# and stores moved to loopback / a temporary directory, ports to 0.
LOOPBACK = {
    'rsi_target: "127.0.0.1:49152"': 'rsi_target: "127.0.0.1:9"',
    '"10.0.0.20"': '"127.0.0.1"', '"10.0.0.5"': '"127.0.0.1"',
    '"192.168.1.1:49152"': '"127.0.0.1:9"', '"0.0.0.0:49152"': '"127.0.0.1:0"',
    '"127.0.0.1:49152"': '"127.0.0.1:0"',
    '"/usr/share/visforce/scenarios/':
        '"' + os.path.join(SRC, "sim", "scenarios") + "/",
}


def free_udp_port(pair=False):
    """A UDP port free now (and the next one too, with pair)."""
    import socket
    while True:
        a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        a.bind(("127.0.0.1", 0))
        port = a.getsockname()[1]
        try:
            if pair:
                b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
                finally:
                    b.close()
            return port
        finally:
            a.close()


class ConfigsStart(unittest.TestCase):
    def test_every_config_serves(self):
        # The twin's own UDP ports moved to free ones (a demo may run).
        LOOPBACK['natnet_listen: "127.0.0.1:1510"'] = (
            f'natnet_listen: "127.0.0.1:{free_udp_port(pair=True)}"')
        LOOPBACK['netft_listen: "127.0.0.1:49153"'] = (
            f'netft_listen: "127.0.0.1:{free_udp_port()}"')
        with tempfile.TemporaryDirectory() as tmp:
            certs = os.path.join(tmp, "certs")
            r = run([os.path.join(SRC, "scripts", "dev-ca"), certs])
            self.assertEqual(r.returncode, 0, r.stderr)
            LOOPBACK['"' + CERTS + "/"] = '"' + certs + "/"
            started = []
            for kind in ["cell", "twin"]:
                for name in SERVICES + (["cellsim"] if kind == "twin" else []):
                    text = read(os.path.join(DEPLOY, "config", kind,
                                             f"{name}.textproto"))
                    for a, b in {**LOOPBACK,
                                 '"/var/lib/visforce/': f'"{tmp}/{kind}_'}.items():
                        text = text.replace(a, b)
                    path = os.path.join(tmp, f"{kind}_{name}.textproto")
                    with open(path, "w") as f:
                        f.write(text)
                    started.append((f"{kind}/{name}", name, subprocess.Popen(
                        [os.path.join(BIN, f"visforce-{name}"),
                         f"--config={path}", "--listen=127.0.0.1:0",
                         "--metrics_listen=127.0.0.1:0"],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                        text=True)))
            try:
                for config, name, p in started:
                    with self.subTest(config=config):
                        line = p.stdout.readline()
                        self.assertIn(f"visforce-{name} serving", line,
                                      line or p.stderr.read())
                        # The compose healthcheck, over TLS.
                        grpc = re.search(r"grpc=(\S+)", line).group(1)
                        r = run([os.path.join(BIN, "visforce"),
                                 f"--cacert={certs}/ca.crt", "health", grpc])
                        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
                        self.assertIn("SERVING", r.stdout)
            finally:
                for _, _, p in started:
                    p.send_signal(signal.SIGTERM)
                for config, _, p in started:
                    p.communicate(timeout=20)


class Dockerfile(unittest.TestCase):
    def test_runtime_packages_are_those_the_binaries_load(self):
        text = read(os.path.join(DEPLOY, "docker", "Dockerfile"))
        runtime = text[text.index("AS runtime"):text.index("AS prometheus")]
        listed = set(re.findall(r"\b(lib[a-z0-9.+-]+)\b",
                                runtime[runtime.index("--no-install-recommends"):
                                        runtime.index("rm -rf")]))
        libraries = set()
        for b in os.listdir(BIN):
            if b.startswith("visforce"):
                out = run(["ldd", os.path.join(BIN, b)]).stdout
                libraries |= set(re.findall(r"=> (/\S+)", out))
        # One dpkg -S for all, by the resolved path.
        paths = sorted({os.path.realpath(lib) for lib in libraries})
        out = run(["dpkg", "-S", *paths]).stdout
        owners = {}
        for line in out.splitlines():
            package, path = line.split(": ", 1)
            owners[path] = package.split(":")[0]
        # usrmerge: dpkg may know a library under /lib rather than /usr/lib.
        missing = {p: p.replace("/usr/lib/", "/lib/", 1)
                   for p in paths if p not in owners}
        if missing:
            out = run(["dpkg", "-S", *missing.values()]).stdout
            for line in out.splitlines():
                package, path = line.split(": ", 1)
                owners["/usr" + path] = package.split(":")[0]
        for path in paths:
            self.assertIn(path, owners, f"no package has {path}")
        needed = set(owners[p] for p in paths)
        self.maxDiff = None
        self.assertEqual(sorted(listed), sorted(needed - BASE_IMAGE_PACKAGES))


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=1)
