"""Phone ingestion service: the phone page, its WebSocket and HTTP API (same as
``netrobot phones``; docs/phones.md).

    python services/phones.py --host 0.0.0.0 --port 8443 --tls-cert shop.pem --tls-key shop.key
"""

from netrobot.cli import run
from netrobot.cli.phones import phones

if __name__ == "__main__":
    run(phones, prog_name="phones")
