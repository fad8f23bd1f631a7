"""The complete native FMU, with the binaries cross-compiled by zig: `fmpy validate` is
clean, the three platform binaries are there, and the win64 and darwin64 binaries export the
FMI 2.0 co-simulation functions and nothing else, read from the PE export table and the Mach-O
symbol table (they cannot run here). This module sorts last among test_native_*: the complete
build started in a child process when test_native_fmu was collected (a cold zig cache first
builds the MinGW runtime) and has had the other tests' time to finish.
"""

from __future__ import annotations

import struct
import zipfile

import pytest

from fmus.catenary_modal.native import build as nb

from test_native_fmu import full_fmu, native_fmu  # noqa: E402  (one build per session)

FMI2_CS_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset",
    "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}


@pytest.fixture(scope="module")
def full_unzipped(tmp_path_factory):
    d = tmp_path_factory.mktemp("native-full-unzipped")
    with zipfile.ZipFile(full_fmu()) as z:
        z.extractall(d)
    return d


def test_complete_build_validates_and_carries_three_platforms():
    from fmpy.validation import validate_fmu

    full = full_fmu()
    assert validate_fmu(str(full)) == []
    with zipfile.ZipFile(full) as z:
        names = set(z.namelist())
    for plat, (_, suffix) in nb.PLATFORMS.items():
        assert f"binaries/{plat}/catenary_modal_native{suffix}" in names
    # same identity and step data as the linux64 build the other tests ran
    with zipfile.ZipFile(full) as a, zipfile.ZipFile(native_fmu()) as b:
        assert a.read("resources/catenary_modal.bin") == b.read("resources/catenary_modal.bin")
        assert a.read("modelDescription.xml") == b.read("modelDescription.xml")


# --- cross-compiled binaries, read not run ---------------------------------------------------

def pe_exports(data: bytes) -> tuple[int, set[str]]:
    """(machine, exported names) of a PE/COFF DLL, from its export directory."""
    assert data[:2] == b"MZ", "not a PE file"
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    assert data[pe:pe + 4] == b"PE\0\0"
    machine, nsect = struct.unpack_from("<HH", data, pe + 4)
    opt_size = struct.unpack_from("<H", data, pe + 20)[0]
    opt = pe + 24
    magic = struct.unpack_from("<H", data, opt)[0]
    assert magic == 0x20B, "not PE32+ (64-bit)"
    exp_rva, _ = struct.unpack_from("<II", data, opt + 112)
    sections = []
    for i in range(nsect):
        s = opt + opt_size + 40 * i
        vsize, va, rawsize, rawptr = struct.unpack_from("<IIII", data, s + 8)
        sections.append((va, max(vsize, rawsize), rawptr))

    def off(rva):
        for va, size, raw in sections:
            if va <= rva < va + size:
                return raw + rva - va
        raise ValueError(f"RVA {rva:#x} outside every section")

    e = off(exp_rva)
    n_names, _, names_rva = struct.unpack_from("<III", data, e + 24)[0], None, struct.unpack_from("<I", data, e + 32)[0]
    names = set()
    for i in range(n_names):
        rva = struct.unpack_from("<I", data, off(names_rva) + 4 * i)[0]
        o = off(rva)
        names.add(data[o:data.index(b"\0", o)].decode())
    return machine, names


def macho_exports(data: bytes) -> tuple[int, int, set[str]]:
    """(cpu type, file type, external defined symbols) of a 64-bit Mach-O file, from LC_SYMTAB."""
    magic, cputype, _, filetype, ncmds, _, _ = struct.unpack_from("<IiiIIII", data, 0)
    assert magic == 0xFEEDFACF, "not a 64-bit little-endian Mach-O file"
    pos, names = 32, set()
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, pos)
        if cmd == 0x2:  # LC_SYMTAB
            symoff, nsyms, stroff, _ = struct.unpack_from("<IIII", data, pos + 8)
            for i in range(nsyms):
                strx, ntype, _, _, _ = struct.unpack_from("<IBBHQ", data, symoff + 16 * i)
                if ntype & 0x01 and (ntype & 0x0E) == 0x0E:  # N_EXT and N_SECT: defined here, exported
                    o = stroff + strx
                    names.add(data[o:data.index(b"\0", o)].decode())
        pos += size
    return cputype, filetype, names


def test_win64_dll_exports_the_fmi2_functions(full_unzipped):
    machine, names = pe_exports((full_unzipped / "binaries" / "win64" / "catenary_modal_native.dll").read_bytes())
    assert machine == 0x8664  # x86-64
    assert FMI2_CS_FUNCTIONS <= names, sorted(FMI2_CS_FUNCTIONS - names)
    assert names == FMI2_CS_FUNCTIONS, f"internal symbols leak: {sorted(names - FMI2_CS_FUNCTIONS)}"


def test_darwin64_dylib_exports_the_fmi2_functions(full_unzipped):
    cpu, ftype, names = macho_exports((full_unzipped / "binaries" / "darwin64" / "catenary_modal_native.dylib").read_bytes())
    assert cpu == 0x01000007 and ftype == 6  # CPU_TYPE_X86_64, MH_DYLIB
    linker = {"__dso_handle", "_mh_dylib_header"}  # defined by the linker in every dylib
    exported = {n[1:] for n in names if n.startswith("_")} - linker
    assert FMI2_CS_FUNCTIONS <= exported, sorted(FMI2_CS_FUNCTIONS - exported)
    assert exported == FMI2_CS_FUNCTIONS, f"internal symbols leak: {sorted(exported - FMI2_CS_FUNCTIONS)}"
