"""Small SSP packages written by hand for the reader's tests: an SSD as text, its FMUs and
any extra (hostile) members, zipped with :mod:`zipfile`."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')


def component(name: str, source: str, connectors=(), parameters=()) -> str:
    """An ssd:Component: connectors (name, kind, type, unit or None), parameters (name,
    type, value text, unit or None)."""
    def unit(u):
        return f" unit={quoteattr(u)}" if u else ""
    cons = "".join(f'<ssd:Connector name={quoteattr(n)} kind="{k}"><ssc:{t}{unit(u)}/>'
                   f"</ssd:Connector>" for n, k, t, u in connectors)
    prms = "".join(f"<ssv:Parameter name={quoteattr(n)}><ssv:{t} value={quoteattr(v)}"
                   f"{unit(u)}/></ssv:Parameter>" for n, t, v, u in parameters)
    binding = (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
               f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{prms}'
               f"</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
               f"</ssd:ParameterBinding></ssd:ParameterBindings>") if parameters else ""
    return (f'<ssd:Component name={quoteattr(name)} type="application/x-fmu-sharedlibrary" '
            f"source={quoteattr(source)}><ssd:Connectors>{cons}</ssd:Connectors>{binding}"
            f"</ssd:Component>")


def connection(se: str, sc: str, ee: str, ec: str, inner: str = "", attrs: str = "") -> str:
    return (f"<ssd:Connection startElement={quoteattr(se)} startConnector={quoteattr(sc)} "
            f"endElement={quoteattr(ee)} endConnector={quoteattr(ec)} {attrs}>{inner}"
            f"</ssd:Connection>")


def ssd(components: list[str], connections: list[str], settings: dict | None, *,
        stop_time: str = "0.5", units: str = "") -> str:
    ann = ("<ssd:Annotations><ssc:Annotation type=\"org.pcsim.run\">"
           + json.dumps(settings) + "</ssc:Annotation></ssd:Annotations>"
           if settings is not None else "")
    return (f'<?xml version="1.0" encoding="UTF-8"?><ssd:SystemStructureDescription {NS} '
            f'name="t" version="1.0"><ssd:System name="s"><ssd:Elements>{"".join(components)}'
            f"</ssd:Elements><ssd:Connections>{''.join(connections)}</ssd:Connections>{ann}"
            f'</ssd:System>{units}<ssd:DefaultExperiment startTime="0" stopTime="{stop_time}"/>'
            f"</ssd:SystemStructureDescription>")


def unit(name: str, factor: float = 1.0, offset: float = 0.0, **exps: int) -> str:
    e = "".join(f' {k}="{v}"' for k, v in exps.items())
    return (f'<ssc:Unit name="{name}"><ssc:BaseUnit{e} factor="{factor!r}" '
            f'offset="{offset!r}"/></ssc:Unit>')


def units(*us: str) -> str:
    return f"<ssd:Units>{''.join(us)}</ssd:Units>"


def write_ssp(dst: Path, ssd_text: str, files: dict[str, Path | bytes],
              extra: list[tuple[zipfile.ZipInfo, bytes]] = ()) -> Path:
    """``dst`` with SystemStructure.ssd = ``ssd_text``, ``files`` (member -> a file or its
    bytes) and ``extra`` members as given (ZipInfo and data: hostile names, links)."""
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd_text)
        for name, src in files.items():
            zf.writestr(name, src.read_bytes() if isinstance(src, Path) else src)
        for info, data in extra:
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data)
    return dst
