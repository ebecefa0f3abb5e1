# yaml-language-server: $schema=../../schemas/pipeline.schema.json
name: counter
description: a counting source through a speed limiter into a recorder (runtime smoke test)
clock: {rate_hz: 50}
nodes:
  ticks:
    plugin: core.counter
    params: {count: 20}
  limit:
    plugin: core.relay
    params: {max_v: 5.0}
    inputs: {twist_in: ticks/twist}
  log:
    plugin: core.recorder
    inputs: {msg: limit/twist_out}
