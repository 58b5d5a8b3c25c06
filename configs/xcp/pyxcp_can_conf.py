# pyxcp's configuration for the controller's XCP slave on CAN
# (`amb hil --link can --iface vcan0 --xcp can:vcan0`, classic frames) with
# the ids of configs/links/can.toml's [xcp] table; python-can's SocketCAN
# backend. For CAN FD (`--can-fd`) set `c.Transport.Can.fd = True`. Pass it
# to pyxcp's tools with `-c configs/xcp/pyxcp_can_conf.py` (docs/xcp.md).
c = get_config()  # noqa: F821 (pyxcp's traitlets loader defines it)
c.Transport.layer = "CAN"
c.Transport.Can.interface = "socketcan"
c.Transport.Can.channel = "vcan0"
c.Transport.Can.can_id_master = 0x7F0
c.Transport.Can.can_id_slave = 0x7F1
c.Transport.Can.fd = False
c.Transport.timeout = 5.0
