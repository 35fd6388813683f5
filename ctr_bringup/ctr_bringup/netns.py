"""Two computers on one desk: network namespaces joined by a veth pair (root only).

Each namespace holds one end of the pair (it never appears in the host's namespace), its own
loopback and an address of :data:`ADDRESSES`, and no route but its link (and the multicast
range on it, for DDS discovery): nothing can leave. Leaving the ``with`` block deletes both
namespaces, which deletes the pair, also when the block raised. Used by the split-hosts test
and bench (``ctr_bringup.split_bench``).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess

#: The two ends' addresses: a private /24 used only inside the namespaces.
ADDRESSES = ("10.231.0.1/24", "10.231.0.2/24")
MULTICAST = "224.0.0.0/4"


def _ip(*argv, check=True):
    return subprocess.run(["ip", *argv], capture_output=True, text=True, check=check,
                          timeout=20)


def unavailable_reason() -> str | None:
    """Why namespaces cannot be made here (None: they can)."""
    if os.geteuid() != 0:
        return "needs root (creates network namespaces and a veth pair)"
    if shutil.which("ip") is None:
        return "needs the ip command (iproute2)"
    return None


class VethNamespaces:
    """Namespaces ``ctr<tag>a`` and ``ctr<tag>b`` joined by veth ``cv<tag>a`` - ``cv<tag>b``."""

    def __init__(self, tag: str | None = None):
        tag = tag or f"{os.getpid() % 100000}"
        self.names = (f"ctr{tag}a", f"ctr{tag}b")
        self.links = (f"cv{tag}a", f"cv{tag}b")
        self.addresses = tuple(address.split("/")[0] for address in ADDRESSES)

    def __enter__(self):
        try:
            for name in self.names:
                _ip("netns", "add", name)
            _ip("link", "add", "name", self.links[0], "netns", self.names[0], "type", "veth",
                "peer", "name", self.links[1], "netns", self.names[1])
            for name, link, address in zip(self.names, self.links, ADDRESSES):
                _ip("-n", name, "addr", "add", address, "dev", link)
                _ip("-n", name, "link", "set", "lo", "up")
                _ip("-n", name, "link", "set", link, "up")
                _ip("-n", name, "route", "add", MULTICAST, "dev", link)
        except subprocess.CalledProcessError as err:
            self.close()
            raise OSError(f"cannot set up the namespaces: {err.stderr.strip()}") from None
        return self

    def __exit__(self, *_exc):
        self.close()

    def close(self):
        for name in self.names:
            _ip("netns", "del", name, check=False)

    def command(self, side: int, argv) -> list:
        """``argv`` run in namespace ``side`` (0 or 1)."""
        return ["ip", "netns", "exec", self.names[side], *argv]

    def counters(self, side: int) -> dict:
        """{"rx_packets", "tx_packets", "rx_bytes", "tx_bytes"} of the veth end of ``side``."""
        shown = json.loads(_ip("-n", self.names[side], "-j", "-s", "link", "show",
                               self.links[side]).stdout)[0]["stats64"]
        return {f"{way}_{unit}": shown[way][unit] for way in ("rx", "tx")
                for unit in ("packets", "bytes")}

    def routes(self, side: int) -> list:
        """Destinations of the routes of namespace ``side`` (every table)."""
        return [route["dst"] for route in json.loads(
            _ip("-n", self.names[side], "-j", "route", "show", "table", "all").stdout)]

    def devices(self, side: int) -> list:
        return [link["ifname"] for link in json.loads(
            _ip("-n", self.names[side], "-j", "link", "show").stdout)]
