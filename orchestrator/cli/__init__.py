"""`pcsim`, the command line: the edge of the package. Nothing else in ``orchestrator``
imports from here.

One module per command group, named after its commands:

==========================  ==============================================
module                      commands
==========================  ==============================================
:mod:`.run`                 ``run``
:mod:`.coupling_study`      ``coupling-study``
:mod:`.sweep`               ``sweep``
:mod:`.validate`            ``validate``
:mod:`.calibrate`           ``calibrate``
:mod:`.synth`               ``synth-measurement``
:mod:`.catenary`            ``droppers``, ``static``, ``wave-speed``
:mod:`.pantograph`          ``build-fmu``, ``receptance``, ``identify``
:mod:`.scenario`            ``scenario-show``, ``scenario-doc``
:mod:`.ssp`                 ``export-ssp``, ``ssp-compare``
==========================  ==============================================

:mod:`.app` builds the parser and turns project errors into one line each and an exit code;
:mod:`.common` holds the options every command shares.
"""

from orchestrator.cli.app import main

__all__ = ["main"]
