"""A running node binds no non-loopback address (the project's DDS profile is in force)."""
import ipaddress
import os
import pathlib
import socket
import struct
import subprocess
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def socket_inodes(pid: int) -> set:
    inodes = set()
    for fd in pathlib.Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    return inodes


def bound_addresses(pid: int) -> list:
    """(protocol, address, port) of every UDP/TCP socket of ``pid``, from /proc/net."""
    inodes = socket_inodes(pid)
    found = []
    for proto in ('udp', 'udp6', 'tcp', 'tcp6'):
        path = pathlib.Path(f'/proc/{pid}/net/{proto}')
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            hex_addr, hex_port = fields[1].split(':')
            raw = bytes.fromhex(hex_addr)
            if len(raw) == 4:
                addr = socket.inet_ntop(socket.AF_INET, struct.pack('<I', int(hex_addr, 16)))
            else:
                words = struct.unpack('<4I', raw)
                addr = socket.inet_ntop(socket.AF_INET6, struct.pack('>4I', *words))
            found.append((proto, addr, int(hex_port, 16)))
    return found


def test_plant_node_binds_loopback_only(tmp_path):
    scenario = tmp_path / 's.yaml'
    scenario.write_text('steps: 10\n')
    env = dict(os.environ)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_loopback.xml')
    from ament_index_python.packages import get_package_prefix
    exe = pathlib.Path(get_package_prefix('fda_plant')) / 'lib' / 'fda_plant' / 'plant'
    proc = subprocess.Popen([str(exe), '--ros-args', '-p', f'scenario:={scenario}'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(3.0)  # discovery sockets are open by now; the plant waits for subscribers
        assert proc.poll() is None, proc.stdout.read().decode()
        addresses = bound_addresses(proc.pid)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert any(proto.startswith('udp') for proto, _, _ in addresses), addresses
    outside = [a for a in addresses if not ipaddress.ip_address(a[1]).is_loopback]
    assert outside == [], f'DDS bound non-loopback addresses: {outside}'


def test_scripts_export_the_profile():
    out = subprocess.run(['bash', '-c', '. scripts/lib.sh && fda_dds_env && fda_claim_domain && '
                          'echo $FASTRTPS_DEFAULT_PROFILES_FILE $ROS_DOMAIN_ID'],
                         cwd=ROOT, capture_output=True, text=True, check=True,
                         env={k: v for k, v in os.environ.items()
                              if k not in ('FDA_DDS_PROFILE', 'FDA_DOMAIN_ID')})
    profile, domain = out.stdout.split()
    assert profile == str(ROOT / 'config' / 'fastdds_loopback.xml')
    assert 1 <= int(domain) <= 100
    bad = subprocess.run(['bash', '-c', '. scripts/lib.sh && fda_dds_env'], cwd=ROOT,
                         capture_output=True, text=True,
                         env=dict(os.environ, FDA_DDS_PROFILE='/nonexistent.xml'))
    assert bad.returncode != 0 and 'FDA_DDS_PROFILE' in bad.stderr
