# Opens a run's results.xdmf in ParaView (pvpython, Debian's paraview 5.11) and prints what it
# holds: the number of output times and, at the last, each block's name, points and arrays.
# Exits non-zero if the file does not open as a temporal collection of the expected blocks.
#   pvpython tests/paraview/open_results.py OUT/results.xdmf fluid shell
import sys

from paraview.simple import XDMFReader, UpdatePipeline, servermanager

path, blocks = sys.argv[1], sys.argv[2:]
reader = XDMFReader(FileNames=[path])
times = list(reader.TimestepValues) if reader.TimestepValues else []
UpdatePipeline(time=times[-1] if times else 0.0, proxy=reader)
data = servermanager.Fetch(reader)
it = data.NewIterator()
it.InitTraversal()
found = []
while not it.IsDoneWithTraversal():
    name = it.GetCurrentMetaData().Get(data.NAME())
    block = it.GetCurrentDataObject()
    arrays = [block.GetPointData().GetArrayName(i) for i in range(block.GetPointData().GetNumberOfArrays())]
    print(f"block {name}: {block.GetNumberOfPoints()} points, arrays {arrays}")
    found.append(name)
    it.GoToNextItem()
print(f"times {len(times)}: {times[:3]} … {times[-1:]}")
missing = [b for b in blocks if not any(f == b or f.startswith(b + "[") for f in found)]
if len(times) < 2 or missing:
    print(f"FAILED: {len(times)} times, missing blocks {missing}")
    sys.exit(1)
print("ok")
