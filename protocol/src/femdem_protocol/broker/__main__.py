"""``python -m femdem_protocol.broker --frontend tcp://*:5555 --backend tcp://*:5556``: standalone broker."""

from .loop import main

if __name__ == "__main__":
    main(prog="python -m femdem_protocol.broker")
