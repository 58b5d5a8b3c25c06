# pyxcp's configuration for the controller's XCP slave on UDP
# (`amb hil --xcp udp:127.0.0.1:5555`); pass it to pyxcp's tools with
# `--config-file configs/xcp/pyxcp_conf.py` (docs/xcp.md).
c = get_config()  # noqa: F821 (pyxcp's traitlets loader defines it)
c.Transport.layer = "ETH"
c.Transport.Eth.host = "127.0.0.1"
c.Transport.Eth.port = 5555
c.Transport.Eth.protocol = "UDP"
c.Transport.timeout = 2.0
