"""Enter a private network namespace with multicast on loopback.

LCM is UDP multicast. Tests and benchmarks that run several LCM processes call
``enter_private_netns()`` first: afterwards this process and every child it starts see only
a loopback interface with a 224.0.0.0/4 route, so no packet can reach another host.
Needs root (CAP_SYS_ADMIN) or unprivileged user namespaces.
"""

from __future__ import annotations

import ctypes
import os
import subprocess

CLONE_NEWNET = 0x40000000
CLONE_NEWUSER = 0x10000000

_entered = False


class NetnsUnavailable(RuntimeError):
    pass


def _unshare(flags: int) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(flags) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err))


def _map_user(uid: int, gid: int) -> None:
    with open("/proc/self/setgroups", "w") as f:
        f.write("deny")
    with open("/proc/self/uid_map", "w") as f:
        f.write(f"0 {uid} 1")
    with open("/proc/self/gid_map", "w") as f:
        f.write(f"0 {gid} 1")


def _ip(*args: str) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise NetnsUnavailable(f"ip {' '.join(args)}: {r.stderr.strip()}")


def enter_private_netns() -> None:
    """Move this process into a fresh network namespace (idempotent)."""
    global _entered
    if _entered:
        return
    uid, gid = os.getuid(), os.getgid()
    try:
        _unshare(CLONE_NEWNET)
    except OSError as e_root:
        try:
            _unshare(CLONE_NEWUSER | CLONE_NEWNET)
            _map_user(uid, gid)
        except OSError as e_user:
            raise NetnsUnavailable(
                f"unshare not permitted (netns: {e_root.strerror}; userns: {e_user.strerror})"
            ) from None
    _ip("link", "set", "lo", "up", "multicast", "on")
    _ip("route", "add", "224.0.0.0/4", "dev", "lo")
    _entered = True
    os.environ["RGD_PRIVATE_NETNS"] = "1"


def in_private_netns() -> bool:
    return _entered
