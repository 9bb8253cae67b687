"""``python -m femdem_macro.service --frontend tcp://*:5555 --backend tcp://*:5556``: standalone broker."""
from .broker import main

if __name__ == "__main__":
    main()
