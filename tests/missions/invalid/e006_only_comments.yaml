# expect: E006 1:1
# A file with nothing but comments.
# mission: alligatr
# format: 1
