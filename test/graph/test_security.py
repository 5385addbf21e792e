"""DDS security (SROS2) with the installed rmw: what the README says about `--secure` holds.

The PyPI wheels' Fast DDS is built without its security plugins, so a node under
ROS_SECURITY_ENABLE=true and the Enforce strategy is refused at creation. If this test fails,
the rmw has gained security: `run --secure` (a keystore and enclaves made for the run) can be
built and tested here, and the README's "DDS security" paragraph is out of date.
"""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

PROBE = """
import rclpy
rclpy.init()
try:
    rclpy.create_node('secure_probe')
except Exception as error:
    print(f'refused: {error}')
else:
    print('created')
"""


def test_the_installed_rmw_refuses_an_enforced_secure_node(ros_env, tmp_path):
    (tmp_path / 'keystore' / 'enclaves' / 'probe').mkdir(parents=True)
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce',
               ROS_SECURITY_KEYSTORE=str(tmp_path / 'keystore'),
               ROS_SECURITY_ENCLAVE_OVERRIDE='/probe')
    result = subprocess.run([sys.executable, '-c', PROBE], env=env, capture_output=True,
                            text=True, timeout=60)
    assert "refused: error creating node: This Fast DDS version doesn't have the security " \
        'libraries' in result.stdout, result.stdout + result.stderr
