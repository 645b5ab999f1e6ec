<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><SetBlackboard output_key="count" value="3"/><Script code="eq := count == 3; st := SUCCESS; isok := st == SUCCESS; s := 'ab' &lt; 'b'"/></Sequence>
  </BehaviorTree>
</root>
