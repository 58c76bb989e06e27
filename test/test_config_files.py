"""Config files: every YAML file in config/ is installed into share/sdc_guidance/config.
"""

from pathlib import Path

import pytest

from packaging_helpers import (CONFIG_FILES, PACKAGE, _assert_installed_matches_sources,
                               _source_files)


@pytest.mark.parametrize('name', CONFIG_FILES)
def test_config_installed(colcon_install, name):
    assert (colcon_install.prefix / 'share' / PACKAGE / 'config' / name).is_file()


def test_every_source_config_file_installed(colcon_install):
    share = colcon_install.prefix / 'share' / PACKAGE
    _assert_installed_matches_sources(
        colcon_install, 'config', _source_files('*.yaml', share / 'config'))





def test_every_vehicle_profile_installed(colcon_install):
    vehicles = colcon_install.prefix / 'share' / PACKAGE / 'config' / 'vehicles'
    sources = Path(__file__).resolve().parents[1] / 'config' / 'vehicles'
    assert _source_files('*.yaml', vehicles) == _source_files('*.yaml', sources) == [
        'ardupilot_dds.yaml', 'mavros.yaml']
