"""Entry point of the local-BA worker process: ``python -m perception.slam.ba_worker RFD WFD``."""

import sys

from perception.slam.bundle import worker_main

if __name__ == "__main__":
    worker_main(int(sys.argv[1]), int(sys.argv[2]))
