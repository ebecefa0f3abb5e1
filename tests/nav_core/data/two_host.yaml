# yaml-language-server: $schema=../../../schemas/pipeline.schema.json
name: two_host
description: >
  A frame source on host robot feeding a speed limiter and a recorder on host base over zenoh
  (tests/nav_core/test_zenoh.py; the tests override the ports with --set hosts.<name>.listen=...).
executor: zenoh
hosts:
  robot: {listen: ["tcp/127.0.0.1:7461"]}
  base: {connect: ["tcp/127.0.0.1:7461"]}
nodes:
  ticks:
    plugin: core.counter
    host: robot
    params: {count: 0, rate_hz: 50, width: 320, height: 240}
  limit:
    plugin: core.relay
    host: base
    params: {max_v: 5.0}
    inputs: {twist_in: ticks/twist}
  log:
    plugin: core.recorder
    host: base
    inputs: {msg: ticks/frame}
