import xml.etree.ElementTree as ET

import pytest

from af_core import ros_env


def test_configure_sets_loopback_profile():
    env = ros_env.configure({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "10.0.0.1"})
    profile = ros_env.loopback_profile_path()
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == profile
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == profile
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env and "ROS_STATIC_PEERS" not in env
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"


def test_opt_out_leaves_profile_alone():
    env = ros_env.configure(
        {"AF_DDS_LOOPBACK": "0", "FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml", "ROS_STATIC_PEERS": "10.0.0.1"}
    )
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/mine.xml"
    assert env["ROS_STATIC_PEERS"] == "10.0.0.1"


def test_profile_names_only_loopback_addresses():
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(ros_env.loopback_profile_path()).getroot()
    addresses = [a.text for a in root.iter(f"{{{ns['f']}}}address")]
    assert addresses and set(addresses) == {"127.0.0.1"}
    assert root.find(".//f:useBuiltinTransports", ns).text == "false"


def test_reserved_domains_are_distinct():
    with ros_env.reserve_domain() as first, ros_env.reserve_domain() as second:
        assert first != second
        assert first in ros_env.DOMAIN_RANGE and second in ros_env.DOMAIN_RANGE


def test_a_just_released_domain_is_not_handed_out_again(monkeypatch, tmp_path):
    # A participant that died without goodbye stays in DDS discovery for its lease: the next run must not meet it.
    monkeypatch.setattr(ros_env, "DOMAIN_LOCK_DIR", tmp_path)
    monkeypatch.setattr(ros_env, "DOMAIN_RANGE", range(1, 4))
    seen = []
    for _ in range(3):
        with ros_env.reserve_domain() as domain:
            seen.append(domain)
    assert sorted(seen) == [1, 2, 3]
    with ros_env.reserve_domain() as domain:  # every domain was just released: one is reused rather than none
        assert domain in (1, 2, 3)


def test_a_symlink_planted_at_a_domain_lock_is_refused(monkeypatch, tmp_path):
    # Another user of the shared temporary directory plants a link where a lock file will be opened: following
    # it would create or truncate the file it points to with our rights.
    locks, victim = tmp_path / "locks", tmp_path / "victim"
    locks.mkdir(mode=0o700)
    victim.write_text("precious\n")
    (locks / "1.lock").symlink_to(victim)
    monkeypatch.setattr(ros_env, "DOMAIN_LOCK_DIR", locks)
    monkeypatch.setattr(ros_env, "DOMAIN_RANGE", range(1, 2))
    with pytest.raises(ros_env.DomainLockError, match=r"1\.lock cannot be opened .*symbolic link"):
        with ros_env.reserve_domain():
            pass
    assert victim.read_text() == "precious\n"


def test_a_symlinked_lock_directory_is_refused_and_a_new_one_is_private(monkeypatch, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "linked").symlink_to(elsewhere)
    monkeypatch.setattr(ros_env, "DOMAIN_LOCK_DIR", tmp_path / "linked")
    with pytest.raises(ros_env.DomainLockError, match="symbolic link"):
        with ros_env.reserve_domain():
            pass
    assert not list(elsewhere.iterdir()), "a lock file was made through the link"
    monkeypatch.setattr(ros_env, "DOMAIN_LOCK_DIR", tmp_path / "fresh")
    with ros_env.reserve_domain() as domain:
        assert (tmp_path / "fresh" / f"{domain}.lock").is_file()
    assert (tmp_path / "fresh").stat().st_mode & 0o777 == 0o700


def test_a_command_refused_its_domain_lock_says_so_in_one_line(tmp_path):
    """``af smoke`` (which reserves a domain first) with the lock directory a planted symlink: exit 1 and one line
    naming the directory, no traceback, nothing started."""
    import os
    import subprocess

    from helpers import AF

    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "af-ros-domains").symlink_to(tmp_path / "elsewhere")
    done = subprocess.run(
        [AF, "smoke"], env={**os.environ, "TMPDIR": str(tmp_path)}, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("af smoke: error: ROS domain lock directory"), done.stderr
    assert str(tmp_path / "af-ros-domains") in lines[0] and "Traceback" not in done.stderr
    assert not list((tmp_path / "elsewhere").iterdir())
