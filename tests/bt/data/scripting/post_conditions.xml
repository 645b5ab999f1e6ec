<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="s := 0; f := 0; p := 0"/><Fallback><AlwaysFailure _onFailure="f += 1" _post="p += 1"/><AlwaysSuccess _onSuccess="s += 10" _post="p += 1"/></Fallback></Sequence>
  </BehaviorTree>
</root>
