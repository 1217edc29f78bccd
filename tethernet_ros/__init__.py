"""tethernet_ros: rectangular tether-net deployment and capture rehearsal."""

__version__ = '0.2.0'
