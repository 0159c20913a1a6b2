# expect:  | mapping
