"""navflow's runtime: plugin API, typed ports, graph loading and validation, executors, transport, CLI."""

import time as _time

STARTED = _time.perf_counter()  # when this process imported the runtime: start-up latencies count from here
