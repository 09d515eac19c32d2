# expect: E006 1:1
# A document marker and nothing after it: the document is null, not a mission.
---
# to be written
