"""Shared fixtures: config paths and small helpers."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = ROOT / 'config'


@pytest.fixture(scope='session')
def paper_config_path() -> Path:
    return CONFIG_DIR / 'paper_deployment.yaml'
