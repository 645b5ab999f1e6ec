<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Fallback><Precondition if="1 &gt; 2"><AlwaysSuccess/></Precondition><Script code="fallback := 1"/></Fallback>
  </BehaviorTree>
</root>
