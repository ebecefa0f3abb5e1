"""Reproductions of the papers' experiments against the simulator (``navflow reproduce <study>``).

Each study builds its graphs from the YAML pipelines in ``pipelines/studies/``, runs them with the
lockstep executor and steers the running :class:`drivers.sim.core.Simulator` between ticks; it never
imports a processing stage (``plugins.*``): stages are reached only through the registry.
"""
